//! Decoding the heads' outputs at a seed into a gripper pose: the approach class's lattice
//! direction, and the best of the angles × depths cell (angle = a·π/angles, depth =
//! depth_min + d·depth_step; released: a·π/12 and (d+1)·0.01 m).

use graspforge_schemas::lattice;

use crate::grasp::Grasp;

/// The grasp head's grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    pub classes: usize,
    pub angles: usize,
    pub depths: usize,
    pub depth_min: f32,
    pub depth_step: f32,
}

pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// The `k` classes with the highest logits, best first (ties to the lower class).
pub fn best_classes(logits: &[f32], k: usize) -> Vec<u16> {
    let mut idx: Vec<u16> = (0..logits.len() as u16).collect();
    idx.sort_by(|&a, &b| {
        logits[b as usize]
            .total_cmp(&logits[a as usize])
            .then(a.cmp(&b))
    });
    idx.truncate(k);
    idx
}

/// The grasp at seed `point` (world position `centre`) for approach `class`, from that
/// seed's `angles·depths` grasp logits (index a·depths + d): the best cell, scored by its
/// sigmoid (the predicted IGS).
pub fn decode_seed(point: u32, centre: [f32; 3], class: u16, logits: &[f32], grid: &Grid) -> Grasp {
    decode_cells(point, centre, class, logits, grid, 1)[0]
}

/// The same for the `k` best cells, best first (ties to the lower cell).
pub fn decode_cells(
    point: u32,
    centre: [f32; 3],
    class: u16,
    logits: &[f32],
    grid: &Grid,
    k: usize,
) -> Vec<Grasp> {
    assert_eq!(
        logits.len(),
        grid.angles * grid.depths,
        "one logit per angle × depth"
    );
    let v = lattice::direction(class as usize, grid.classes);
    let v = [v[0] as f32, v[1] as f32, v[2] as f32];
    let mut cells: Vec<usize> = (0..logits.len()).collect();
    cells.sort_by(|&a, &b| logits[b].total_cmp(&logits[a]).then(a.cmp(&b)));
    cells
        .into_iter()
        .take(k.max(1))
        .map(|cell| {
            let (a, d) = (cell / grid.depths, cell % grid.depths);
            Grasp::new(
                point,
                centre,
                v,
                std::f32::consts::PI * a as f32 / grid.angles as f32,
                grid.depth_min + grid.depth_step * d as f32,
                sigmoid(logits[cell]),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use graspforge_stages::common::gripper_frame::gripper_rotation;
    use parry3d::math::Vector as Vec3;

    #[test]
    fn a_hand_made_prediction_decodes_to_the_expected_pose() {
        let grid = Grid {
            classes: lattice::CLASSES,
            angles: 12,
            depths: 7,
            depth_min: 0.01,
            depth_step: 0.01,
        };
        // Approach logits: class 613 is the best, 17 the second.
        let mut approach = vec![-3.0f32; lattice::CLASSES];
        approach[613] = 2.5;
        approach[17] = 1.0;
        assert_eq!(best_classes(&approach, 2), [613, 17]);
        // Grasp logits: angle 3, depth 4 is the best cell.
        let mut g = vec![-5.0f32; 84];
        g[3 * 7 + 4] = 1.0;
        g[0] = 0.5;
        let centre = [0.1, -0.2, 0.05];
        let grasp = decode_seed(9, centre, 613, &g, &grid);
        let v = lattice::direction(613, lattice::CLASSES);
        let v = Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32);
        assert!((grasp.angle - std::f32::consts::PI / 4.0).abs() < 1e-6);
        assert!((grasp.depth - 0.05).abs() < 1e-6);
        let want = Vec3::from(centre) - v * 0.05;
        assert!(
            (Vec3::from(grasp.position) - want).length() < 1e-6,
            "{grasp:?}"
        );
        let q = gripper_rotation(v, std::f32::consts::PI / 4.0);
        assert!(grasp.rotation().dot(q).abs() > 1.0 - 1e-6, "{grasp:?}");
        assert!((grasp.score - sigmoid(1.0)).abs() < 1e-6);
        assert_eq!(grasp.point, 9);
        // The two best cells, best first: (3, 4) then (0, 0).
        let two = decode_cells(9, centre, 613, &g, &grid, 2);
        assert_eq!(two[0], grasp);
        assert!(two[1].angle.abs() < 1e-6 && (two[1].depth - 0.01).abs() < 1e-6);
        // The gripper's z is the approach, and its x (the closing axis) is perpendicular.
        let z = grasp.rotation() * Vec3::Z;
        assert!((z - v).length() < 1e-5);
        assert!((grasp.rotation() * Vec3::X).dot(v).abs() < 1e-5);
    }
}
