//! A rendered view as compressed images (encoding `gfimg1`), and back to hits.
//!
//! A view stores, per pixel, whether its ray hit something and what (instance + 1, 0 = no
//! hit), and per hit the ray length quantised to `depth_quantum` and the normal in a 16-bit
//! octahedral encoding. Each stream is predicted from its neighbours (depth linearly from the
//! two pixels to the left, the normal from the previous hit), written as zigzag varints and
//! zstd-compressed. Decoding casts the camera's own ray through the pixel (`Camera::ray`, the
//! code that rendered it), so a rebuilt point lies within half a quantum of the rendered one
//! along that ray, and the normal within 0.006°.

use parry3d::math::Vector as Vec3;

use crate::common::camera::Camera;
use crate::common::geometry::Hit;

pub const ENCODING: &str = "gfimg1";
/// zstd level: 3 is zstd's default; higher levels cost more time than they save here.
const LEVEL: i32 = 3;
const OCT_MAX: f32 = 65535.0;

/// One view's compressed images.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewImages {
    pub num_hits: u32,
    pub depth_quantum: f64,
    pub depth: Vec<u8>,
    pub normals: Vec<u8>,
    pub instances: Vec<u8>,
}

impl ViewImages {
    pub fn stored_bytes(&self) -> usize {
        self.depth.len() + self.normals.len() + self.instances.len()
    }
}

/// Why a stored view does not decode.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("{stream}: {detail}")]
    Corrupt {
        stream: &'static str,
        detail: String,
    },
}

fn corrupt(stream: &'static str, detail: impl Into<String>) -> ImageError {
    ImageError::Corrupt {
        stream,
        detail: detail.into(),
    }
}

/// Compress the pixels `cam` rendered (row-major, as `SceneGeometry::render` returns them).
/// The ray length is measured from the camera to the point, so noise added along the ray is
/// kept.
pub fn encode(cam: &Camera, pixels: &[Option<Hit>], depth_quantum: f64) -> ViewImages {
    let w = cam.width as usize;
    assert_eq!(pixels.len(), w * cam.height as usize, "one entry per pixel");
    let mut inst = Vec::with_capacity(pixels.len());
    let mut depth = Vec::new();
    let mut nrm = Vec::new();
    // The quantised depth and octahedral normal of this row and the one above (None: no
    // hit), for the predictors.
    let mut rows = Rows::new(w);
    let mut hits = 0u32;
    for (v, row) in pixels.chunks(w).enumerate() {
        rows.next_row(v);
        for (u, p) in row.iter().enumerate() {
            let Some(h) = p else {
                put_varint(&mut inst, 0);
                rows.cur[u] = None;
                continue;
            };
            hits += 1;
            put_varint(&mut inst, h.instance as u64 + 1);
            let t = (h.point - cam.position).length() as f64;
            let d = (t / depth_quantum).round() as i64;
            let o = oct_encode(h.normal);
            let (pd, po) = rows.predict(u);
            put_varint(&mut depth, zigzag(d - pd));
            put_varint(&mut nrm, zigzag(o[0] as i64 - po[0] as i64));
            put_varint(&mut nrm, zigzag(o[1] as i64 - po[1] as i64));
            rows.cur[u] = Some((d, o));
        }
    }
    // zstd's buffer has room for the worst case (the raw size); a shard keeps a hundred of
    // these, so each keeps only what it uses.
    let z = |v: Vec<u8>| {
        let mut c = zstd::bulk::compress(&v, LEVEL).expect("zstd compresses any input");
        c.shrink_to_fit();
        c
    };
    ViewImages {
        num_hits: hits,
        depth_quantum,
        depth: z(depth),
        normals: z(nrm),
        instances: z(inst),
    }
}

/// The view's hits in pixel order (the order `render` gave them), rebuilt through `cam`.
pub fn decode(cam: &Camera, img: &ViewImages) -> Result<Vec<Hit>, ImageError> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let n = w * h;
    let unz = |name: &'static str, b: &[u8]| {
        zstd::stream::decode_all(b).map_err(|e| corrupt(name, format!("zstd: {e}")))
    };
    let inst = unz("instances", &img.instances)?;
    let depth = unz("depth", &img.depth)?;
    let nrm = unz("normals", &img.normals)?;
    if !(img.depth_quantum.is_finite() && img.depth_quantum > 0.0) {
        return Err(corrupt("depth_quantum", format!("{}", img.depth_quantum)));
    }
    let (mut ri, mut rd, mut rn) = (Reader::new(&inst), Reader::new(&depth), Reader::new(&nrm));
    let mut rows = Rows::new(w);
    let mut out = Vec::with_capacity(img.num_hits as usize);
    for i in 0..n {
        let (u, v) = (i % w, i / w);
        if u == 0 {
            rows.next_row(v);
        }
        let id = ri.varint("instances")?;
        if id == 0 {
            rows.cur[u] = None;
            continue;
        }
        let (pd, po) = rows.predict(u);
        let d = pd + unzigzag(rd.varint("depth")?);
        let o0 = po[0] as i64 + unzigzag(rn.varint("normals")?);
        let o1 = po[1] as i64 + unzigzag(rn.varint("normals")?);
        if !(0..=u16::MAX as i64).contains(&o0) || !(0..=u16::MAX as i64).contains(&o1) {
            return Err(corrupt("normals", format!("pixel {i}: code out of range")));
        }
        if d < 0 {
            return Err(corrupt("depth", format!("pixel {i}: negative depth")));
        }
        let o = [o0 as u16, o1 as u16];
        rows.cur[u] = Some((d, o));
        let ray = cam.ray(u as u32, v as u32);
        let t = (d as f64 * img.depth_quantum) as f32;
        out.push(Hit {
            point: ray.point_at(t),
            normal: oct_decode(o),
            instance: u32::try_from(id - 1)
                .map_err(|_| corrupt("instances", format!("pixel {i}: id {id}")))?,
            depth: t,
        });
    }
    for (name, r) in [("instances", &ri), ("depth", &rd), ("normals", &rn)] {
        if r.pos != r.data.len() {
            return Err(corrupt(name, "bytes left after the last pixel"));
        }
    }
    if out.len() != img.num_hits as usize {
        return Err(corrupt(
            "instances",
            format!("{} hits, the row says {}", out.len(), img.num_hits),
        ));
    }
    Ok(out)
}

/// The quantised depth and normal code of the current row and the row above.
struct Rows {
    cur: Vec<Option<(i64, [u16; 2])>>,
    up: Vec<Option<(i64, [u16; 2])>>,
}

impl Rows {
    fn new(w: usize) -> Self {
        Rows {
            cur: vec![None; w],
            up: vec![None; w],
        }
    }
    /// Start row `v`: the finished row becomes the one above (none above row 0).
    fn next_row(&mut self, v: usize) {
        std::mem::swap(&mut self.cur, &mut self.up);
        if v == 0 {
            self.up.fill(None);
        }
        self.cur.fill(None);
    }
    /// The prediction for column `u`: depth linear in the two pixels to its left, else the
    /// one to its left, else the one above; the normal from the left, else above.
    fn predict(&self, u: usize) -> (i64, [u16; 2]) {
        let left = if u >= 1 { self.cur[u - 1] } else { None };
        let left2 = if u >= 2 { self.cur[u - 2] } else { None };
        match (left, left2, self.up[u]) {
            (Some(a), Some(b), _) => (2 * a.0 - b.0, a.1),
            (Some(a), None, _) => a,
            (None, _, Some(a)) => a,
            _ => (0, [32768, 32768]),
        }
    }
}

/// A unit vector in the octahedral encoding, 16 bits per coordinate.
pub fn oct_encode(n: Vec3) -> [u16; 2] {
    let s = n.x.abs() + n.y.abs() + n.z.abs();
    let (mut x, mut y) = if s > 0.0 {
        (n.x / s, n.y / s)
    } else {
        (0.0, 0.0)
    };
    if n.z < 0.0 {
        let (ox, oy) = (x, y);
        x = (1.0 - oy.abs()) * ox.signum_nonzero();
        y = (1.0 - ox.abs()) * oy.signum_nonzero();
    }
    let e = |v: f32| ((v.clamp(-1.0, 1.0) * 0.5 + 0.5) * OCT_MAX).round() as u16;
    [e(x), e(y)]
}

pub fn oct_decode(o: [u16; 2]) -> Vec3 {
    let x = o[0] as f32 / OCT_MAX * 2.0 - 1.0;
    let y = o[1] as f32 / OCT_MAX * 2.0 - 1.0;
    let z = 1.0 - x.abs() - y.abs();
    let (x, y) = if z < 0.0 {
        (
            (1.0 - y.abs()) * x.signum_nonzero(),
            (1.0 - x.abs()) * y.signum_nonzero(),
        )
    } else {
        (x, y)
    };
    Vec3::new(x, y, z).normalize()
}

trait SignumNonZero {
    fn signum_nonzero(self) -> f32;
}
impl SignumNonZero for f32 {
    fn signum_nonzero(self) -> f32 {
        if self >= 0.0 { 1.0 } else { -1.0 }
    }
}

fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}
fn unzigzag(v: u64) -> i64 {
    ((v >> 1) as i64) ^ -((v & 1) as i64)
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(data: &'a [u8]) -> Self {
        Reader { data, pos: 0 }
    }
    fn varint(&mut self, stream: &'static str) -> Result<u64, ImageError> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let b = *self
                .data
                .get(self.pos)
                .ok_or_else(|| corrupt(stream, "ends before the last pixel"))?;
            self.pos += 1;
            v |= ((b & 0x7f) as u64) << shift;
            if b < 0x80 {
                return Ok(v);
            }
        }
        Err(corrupt(stream, "varint longer than 64 bits"))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The angle between two unit vectors, precise near 0 (unlike acos of the dot).
    pub fn angle_deg(a: Vec3, b: Vec3) -> f32 {
        a.cross(b).length().atan2(a.dot(b)).to_degrees()
    }

    #[test]
    fn octahedral_normals_round_trip_within_six_thousandths_of_a_degree() {
        let mut worst = 0.0f32;
        for i in 0..2000 {
            // A spiral over the sphere, poles and axes included.
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / 2000.0;
            let r = (1.0 - z * z).sqrt();
            let a = i as f32 * 2.399_963;
            for n in [
                Vec3::new(r * a.cos(), r * a.sin(), z),
                Vec3::Z,
                -Vec3::Z,
                Vec3::X,
                -Vec3::Y,
            ] {
                let back = oct_decode(oct_encode(n));
                worst = worst.max(angle_deg(n, back));
            }
        }
        assert!(worst < 0.006, "worst {worst}°");
    }

    #[test]
    fn varints_and_zigzag_round_trip() {
        let vals = [
            0i64,
            1,
            -1,
            63,
            -64,
            300,
            -300,
            i32::MAX as i64,
            i64::MIN / 4,
        ];
        let mut b = Vec::new();
        for v in vals {
            put_varint(&mut b, zigzag(v));
        }
        let mut r = Reader::new(&b);
        for v in vals {
            assert_eq!(unzigzag(r.varint("t").unwrap()), v);
        }
        assert!(r.varint("t").is_err());
    }
}
