# graspforge on Kubernetes: an Indexed Job of WORKERS pods, pod i running
# `graspforge run RECIPE --store STORE --worker i/WORKERS` (the completion index is the worker
# index), all against one S3-compatible store. No pod coordinates another; the store's
# create-only log is all they share, so a pod that dies is restarted (backoffLimitPerIndex)
# and redoes only its uncommitted shards.
#
# The ${...} names are parameters; render.sh fills them (with the defaults it lists) and
# prints the manifest:
#
#   deploy/k8s/render.sh IMAGE=registry.example.org/graspforge:0.1.0 WORKERS=64 \
#     STORE=s3://lab-grasps/simgrasp | kubectl apply -f -
#
# The S3 credentials come from the Secret S3_SECRET (keys AWS_ACCESS_KEY_ID,
# AWS_SECRET_ACCESS_KEY and, optional, AWS_REGION, AWS_ENDPOINT and AWS_ALLOW_HTTP):
#
#   kubectl create secret generic graspforge-s3 --from-literal=AWS_ACCESS_KEY_ID=... \
#     --from-literal=AWS_SECRET_ACCESS_KEY=... --from-literal=AWS_REGION=us-east-1
#
# docs/cluster.md walks through a whole run, the finishing verify/status/tag included.
apiVersion: batch/v1
kind: Job
metadata:
  name: ${NAME}
  labels:
    app.kubernetes.io/name: graspforge
    app.kubernetes.io/instance: ${NAME}
spec:
  completionMode: Indexed
  completions: ${WORKERS}
  parallelism: ${WORKERS}
  backoffLimitPerIndex: 3
  maxFailedIndexes: 0
  ttlSecondsAfterFinished: 604800
  template:
    metadata:
      labels:
        app.kubernetes.io/name: graspforge
        app.kubernetes.io/instance: ${NAME}
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: worker
          image: ${IMAGE}
          imagePullPolicy: IfNotPresent
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec graspforge run "$GRASPFORGE_RECIPE" --store "$GRASPFORGE_STORE"
              --worker "$JOB_COMPLETION_INDEX/$GRASPFORGE_WORKERS"
              --threads "$GRASPFORGE_THREADS" --wait 86400
          env:
            - name: GRASPFORGE_RECIPE
              value: ${RECIPE}
            - name: GRASPFORGE_STORE
              value: ${STORE}
            - name: GRASPFORGE_WORKERS
              value: "${WORKERS}"
            - name: GRASPFORGE_THREADS
              value: "${CPU}"
          envFrom:
            - secretRef:
                name: ${S3_SECRET}
          resources:
            requests:
              cpu: "${CPU}"
              memory: ${MEMORY}
            limits:
              cpu: "${CPU}"
              memory: ${MEMORY}
