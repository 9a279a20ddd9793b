//! Bounding volume hierarchy over triangles (binned surface area heuristic),
//! used for frustum culling.

use crate::mesh::Aabb;

/// Most triangles in a leaf unless they cannot be separated.
const MAX_LEAF: usize = 8;
/// Depth limit (the traversal stack holds two entries per level).
pub(crate) const MAX_DEPTH: usize = 40;
const BINS: usize = 16;

/// A node: a leaf when `count > 0` (triangles `start..start + count` of the
/// reordered list), else an inner node with children `start` and
/// `start + 1`, split along `axis` (the first child holds the lower
/// centroids).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Node {
    pub(crate) min: [f32; 3],
    pub(crate) max: [f32; 3],
    pub(crate) start: u32,
    pub(crate) count: u32,
    pub(crate) axis: u32,
}

fn area(b: &Aabb) -> f32 {
    if b.is_empty() {
        return 0.0;
    }
    let d = [
        b.max[0] - b.min[0],
        b.max[1] - b.min[1],
        b.max[2] - b.min[2],
    ];
    d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
}

/// Build a hierarchy over the boxes; returns the nodes (root first) and the
/// order in which the leaves reference the boxes.
pub(crate) fn build(boxes: &[Aabb]) -> (Vec<Node>, Vec<u32>) {
    let mut order: Vec<u32> = (0..boxes.len() as u32).collect();
    let centroids: Vec<[f32; 3]> = boxes.iter().map(Aabb::center).collect();
    let mut nodes = vec![Node {
        min: [0.0; 3],
        max: [0.0; 3],
        start: 0,
        count: 0,
        axis: 0,
    }];
    split(boxes, &centroids, &mut order, 0, 0, &mut nodes, 0);
    (nodes, order)
}

#[allow(clippy::too_many_arguments)]
fn split(
    boxes: &[Aabb],
    centroids: &[[f32; 3]],
    order: &mut [u32],
    offset: usize,
    node: usize,
    nodes: &mut Vec<Node>,
    depth: usize,
) {
    let mut bounds = Aabb::EMPTY;
    let mut cbounds = Aabb::EMPTY;
    for &i in order.iter() {
        bounds.union(&boxes[i as usize]);
        cbounds.grow(centroids[i as usize]);
    }
    if bounds.is_empty() {
        bounds = Aabb {
            min: [0.0; 3],
            max: [0.0; 3],
        };
    }
    nodes[node].min = bounds.min;
    nodes[node].max = bounds.max;
    let n = order.len();
    let make_leaf = |nodes: &mut Vec<Node>| {
        nodes[node].start = offset as u32;
        nodes[node].count = n as u32;
    };
    if n <= MAX_LEAF || depth >= MAX_DEPTH {
        make_leaf(nodes);
        return;
    }
    // Best split over all three axes and BINS - 1 planes each.
    let mut best: Option<(f32, usize, usize)> = None; // (cost, axis, bin)
    for axis in 0..3 {
        let lo = cbounds.min[axis];
        let ext = cbounds.max[axis] - lo;
        if ext.is_nan() || ext <= 0.0 {
            continue;
        }
        let mut bin_box = [Aabb::EMPTY; BINS];
        let mut bin_n = [0usize; BINS];
        for &i in order.iter() {
            let b = bin_of(centroids[i as usize][axis], lo, ext);
            bin_box[b].union(&boxes[i as usize]);
            bin_n[b] += 1;
        }
        let mut right_area = [0.0f32; BINS];
        let mut right_n = [0usize; BINS];
        let mut acc = Aabb::EMPTY;
        let mut cnt = 0;
        for b in (1..BINS).rev() {
            acc.union(&bin_box[b]);
            cnt += bin_n[b];
            right_area[b] = area(&acc);
            right_n[b] = cnt;
        }
        let mut acc = Aabb::EMPTY;
        let mut cnt = 0;
        for b in 0..BINS - 1 {
            acc.union(&bin_box[b]);
            cnt += bin_n[b];
            if cnt == 0 || right_n[b + 1] == 0 {
                continue;
            }
            let cost = area(&acc) * cnt as f32 + right_area[b + 1] * right_n[b + 1] as f32;
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, b));
            }
        }
    }
    let Some((_, axis, bin)) = best else {
        // All centroids coincide: nothing to separate.
        make_leaf(nodes);
        return;
    };
    let lo = cbounds.min[axis];
    let ext = cbounds.max[axis] - lo;
    // Stable partition: keeps the build deterministic and simple.
    let (mut left, mut right): (Vec<u32>, Vec<u32>) = order
        .iter()
        .partition(|&&i| bin_of(centroids[i as usize][axis], lo, ext) <= bin);
    let mid = left.len();
    left.append(&mut right);
    order.copy_from_slice(&left);
    children(
        boxes, centroids, order, offset, node, nodes, depth, mid, axis,
    );
}

#[allow(clippy::too_many_arguments)]
fn children(
    boxes: &[Aabb],
    centroids: &[[f32; 3]],
    order: &mut [u32],
    offset: usize,
    node: usize,
    nodes: &mut Vec<Node>,
    depth: usize,
    mid: usize,
    axis: usize,
) {
    let first = nodes.len();
    let blank = nodes[node];
    nodes.push(blank);
    nodes.push(blank);
    nodes[node].start = first as u32;
    nodes[node].count = 0;
    nodes[node].axis = axis as u32;
    let (l, r) = order.split_at_mut(mid);
    split(boxes, centroids, l, offset, first, nodes, depth + 1);
    split(
        boxes,
        centroids,
        r,
        offset + mid,
        first + 1,
        nodes,
        depth + 1,
    );
}

fn bin_of(c: f32, lo: f32, ext: f32) -> usize {
    let b = ((c - lo) / ext * BINS as f32) as usize;
    b.min(BINS - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(x: f32, y: f32, z: f32) -> Aabb {
        Aabb {
            min: [x, y, z],
            max: [x + 0.5, y + 0.5, z + 0.5],
        }
    }

    #[test]
    fn leaves_cover_every_box_once() {
        let boxes: Vec<Aabb> = (0..500)
            .map(|i| cube((i % 13) as f32, (i / 13 % 7) as f32, (i % 3) as f32))
            .collect();
        let (nodes, order) = build(&boxes);
        let mut seen = vec![0; boxes.len()];
        for n in &nodes {
            if n.count > 0 {
                for k in n.start..n.start + n.count {
                    let b = &boxes[order[k as usize] as usize];
                    seen[order[k as usize] as usize] += 1;
                    for a in 0..3 {
                        assert!(b.min[a] >= n.min[a] && b.max[a] <= n.max[a]);
                    }
                }
            } else {
                for c in [n.start, n.start + 1] {
                    let c = &nodes[c as usize];
                    for a in 0..3 {
                        assert!(c.min[a] >= n.min[a] && c.max[a] <= n.max[a]);
                    }
                }
            }
        }
        assert!(seen.iter().all(|&s| s == 1));
    }

    #[test]
    fn identical_boxes_make_one_leaf() {
        let boxes = vec![cube(1.0, 1.0, 1.0); 20];
        let (nodes, order) = build(&boxes);
        assert_eq!(nodes.len(), 1);
        assert_eq!(nodes[0].count, 20);
        assert_eq!(order.len(), 20);
    }
}
