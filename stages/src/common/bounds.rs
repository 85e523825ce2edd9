//! An axis-aligned box as three-float arrays: the ray tracer's BVH builds with it and the
//! bucketed FPS prunes with it.

#[derive(Clone, Copy)]
pub(crate) struct Bounds {
    pub(crate) min: [f32; 3],
    pub(crate) max: [f32; 3],
}

impl Bounds {
    pub(crate) const EMPTY: Bounds = Bounds {
        min: [f32::INFINITY; 3],
        max: [f32::NEG_INFINITY; 3],
    };
    /// The box of one point.
    pub(crate) fn point(p: [f32; 3]) -> Bounds {
        Bounds { min: p, max: p }
    }
    pub(crate) fn grow(&mut self, o: &Bounds) {
        for a in 0..3 {
            self.min[a] = self.min[a].min(o.min[a]);
            self.max[a] = self.max[a].max(o.max[a]);
        }
    }
    /// Half the surface area (the SAH's weight); 0 for an empty box.
    pub(crate) fn half_area(&self) -> f32 {
        let d = [
            (self.max[0] - self.min[0]).max(0.0),
            (self.max[1] - self.min[1]).max(0.0),
            (self.max[2] - self.min[2]).max(0.0),
        ];
        d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
    }
    /// The squared distance from `c` to the box (0 inside). Float rounding is monotone, so a
    /// box inside another is never computed nearer than it.
    pub(crate) fn gap(&self, c: [f32; 3]) -> f32 {
        let gap = |a: usize| (self.min[a] - c[a]).max(c[a] - self.max[a]).max(0.0);
        let (gx, gy, gz) = (gap(0), gap(1), gap(2));
        gx * gx + gy * gy + gz * gz
    }
}
