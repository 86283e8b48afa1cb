//! Wavefront OBJ reader: `v` vertices (with optional `r g b` after x y z) and `f` faces.

use crate::error::Result;
use crate::mesh::{RawMesh, push_fan};
use crate::parse_error;
use crate::points::{Attributes, RawPoints, color_channel};
use crate::scan::{lines, parse_f32, parse_i64, show, words};

/// Parses an OBJ file. Face corners may be `i`, `i/t`, `i//n` or `i/t/n`, with 1-based or
/// negative (relative to the vertices so far) indices; polygons are fan-triangulated. Vertex
/// colours are read when every vertex has six values (the common `v x y z r g b`
/// extension, r g b in 0..1). Everything else (`vt`, `vn`, groups, materials, lines) is
/// ignored.
pub(crate) fn parse(bytes: &[u8], name: &str) -> Result<RawMesh> {
    if bytes.is_empty() {
        return Err(parse_error(name, "empty file"));
    }
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut colors: Vec<[u8; 3]> = Vec::new();
    let mut all_colored = true;
    let mut triangles = Vec::new();
    let mut corners = Vec::new();
    for (line_no, line) in lines(bytes) {
        let mut w = words(line);
        let err = |msg: String| parse_error(name, format!("line {line_no}: {msg}"));
        match w.next() {
            Some(b"v") => {
                let mut value = || -> Result<f32> {
                    let token = w.next().ok_or_else(|| err("a vertex needs x y z".to_owned()))?;
                    parse_f32(token)
                        .ok_or_else(|| err(format!("expected a number, found `{}`", show(token))))
                };
                positions.push([value()?, value()?, value()?]);
                let rest: [Option<f32>; 3] = std::array::from_fn(|_| w.next().and_then(parse_f32));
                match rest {
                    [Some(r), Some(g), Some(b)] if all_colored => {
                        colors.push([r, g, b].map(|v| color_channel(f64::from(v), true)));
                    }
                    _ => all_colored = false,
                }
            }
            Some(b"f") => {
                corners.clear();
                for corner in w {
                    let index = corner.split(|&b| b == b'/').next().unwrap_or_default();
                    let i = parse_i64(index).ok_or_else(|| {
                        err(format!("expected a vertex index, found `{}`", show(corner)))
                    })?;
                    corners.push(resolve(i, positions.len()).ok_or_else(|| {
                        err(format!(
                            "vertex index {i} out of range ({} vertices so far)",
                            positions.len()
                        ))
                    })?);
                }
                push_fan(&mut triangles, &corners);
            }
            _ => {}
        }
    }
    let colored = all_colored && !positions.is_empty();
    let mut points =
        RawPoints::with_capacity(positions.len(), Attributes { normals: false, colors: colored });
    for (i, p) in positions.into_iter().enumerate() {
        points.push(p, [0.0; 3], colors.get(i).copied().unwrap_or_default());
    }
    Ok(RawMesh { points, triangles, has_faces: true })
}

/// A 0-based index from an OBJ index: `1..=n` counts from the first vertex, `-1` is the
/// latest one. Indices that name a vertex not yet defined are kept (a later `v` may define
/// it; the mesh check catches those that stay undefined), but 0 is never valid.
fn resolve(index: i64, defined: usize) -> Option<u32> {
    let zero_based = if index > 0 {
        index - 1
    } else if index < 0 {
        i64::try_from(defined).ok()?.checked_add(index)?
    } else {
        return None;
    };
    u32::try_from(zero_based).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(r: Result<RawMesh>) -> String {
        r.map(|_| ()).unwrap_err().to_string()
    }

    #[test]
    fn reads_all_face_forms_and_negative_indices() {
        let text = b"# c\no x\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n\
                     f 1/1/1 2/1/1 3/1/1 4/1/1\nf 1//1 2//1 3//1\nf -4 -3 -2\ns off\n";
        let m = parse(text, "m").unwrap();
        assert_eq!(m.points.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2], [0, 1, 2]]);
        assert!(m.points.colors.is_none());
    }

    #[test]
    fn reads_vertex_colours_when_every_vertex_has_them() {
        let m = parse(b"v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\n", "m").unwrap();
        assert_eq!(m.points.colors.unwrap()[2], [0, 0, 255]);
        let m = parse(b"v 0 0 0 1 0 0\nv 1 0 0\n", "m").unwrap();
        assert!(m.points.colors.is_none());
    }

    #[test]
    fn rejects_bad_input() {
        assert!(msg(parse(b"", "m")).contains("empty"));
        let e = msg(parse(b"v 0 0 0\nv 1 nope 0\n", "m"));
        assert!(e.contains("line 2") && e.contains("`nope`"), "{e}");
        assert!(msg(parse(b"v 0 0\n", "m")).contains("needs x y z"));
        let e = msg(parse(b"v 0 0 0\nf 1 0 1\n", "m"));
        assert!(e.contains("line 2: vertex index 0 out of range"), "{e}");
        assert!(msg(parse(b"v 0 0 0\nf -2 1 1\n", "m")).contains("index -2"));
        assert!(msg(parse(b"f a b c\n", "m")).contains("`a`"));
    }

    #[test]
    fn resolves_indices() {
        assert_eq!(resolve(1, 0), Some(0));
        assert_eq!(resolve(-1, 5), Some(4));
        assert_eq!(resolve(-6, 5), None);
        assert_eq!(resolve(0, 5), None);
        assert_eq!(resolve(i64::MAX, 5), None);
    }
}
