//! What physics needs of an object, read from `objects`: mass, inertia, friction and convex
//! parts. `scenes` drops bodies with it, `simulate` builds its trial worlds from it.

use graspforge_pipeline::{ShardContext, StageError};
use graspforge_schemas::objects as oschema;
use parry3d::math::Vector as Vec3;

use super::columns::Rows;

/// What physics needs of an object.
#[derive(Debug, Clone)]
pub struct Body {
    pub mass: f64,
    /// Row-major inertia about the centre of mass.
    pub inertia: [f64; 9],
    pub friction: f64,
    /// Convex parts, object frame.
    pub hulls: Vec<Vec<Vec3>>,
}

impl Body {
    /// The same object scaled uniformly by `s` at the same density: mass × s³, inertia × s⁵.
    pub fn scaled(&self, s: f64) -> Body {
        if s == 1.0 {
            return self.clone();
        }
        Body {
            mass: self.mass * s.powi(3),
            inertia: self.inertia.map(|x| x * s.powi(5)),
            friction: self.friction,
            hulls: self
                .hulls
                .iter()
                .map(|h| h.iter().map(|v| *v * s as f32).collect())
                .collect(),
        }
    }
}

pub fn load_body(ctx: &ShardContext, id: &str) -> Result<Option<Body>, StageError> {
    let objs = ctx
        .inputs
        .read(crate::names::OBJECTS, id, oschema::OBJECTS)?;
    let Some(b) = objs.iter().find(|b| b.num_rows() > 0) else {
        return Ok(None); // rejected by `objects`
    };
    let r = Rows::new(oschema::OBJECTS, b);
    let inertia: [f64; 9] = r
        .f64s("inertia", 0)?
        .and_then(|v| v.try_into().ok())
        .ok_or_else(|| StageError::new(format!("objects/{id}: inertia is not 9 numbers")))?;
    let mut hulls = Vec::new();
    for hb in ctx
        .inputs
        .read(crate::names::OBJECTS, id, oschema::OBJECT_HULLS)?
    {
        let h = Rows::new(oschema::OBJECT_HULLS, &hb);
        for i in 0..h.len() {
            let v = h.f32_list("vertices", i)?;
            hulls.push(
                v.chunks_exact(3)
                    .map(|c| Vec3::new(c[0], c[1], c[2]))
                    .collect(),
            );
        }
    }
    Ok(Some(Body {
        mass: r.f64("mass", 0)?,
        inertia,
        friction: r.f64("friction", 0)?,
        hulls,
    }))
}
