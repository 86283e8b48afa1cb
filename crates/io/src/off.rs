//! OFF reader: `OFF`, `COFF` (per-vertex colour), `NOFF` (per-vertex normal), `CNOFF`.

use crate::error::Result;
use crate::limits::prealloc;
use crate::mesh::{RawMesh, push_fan};
use crate::points::{Attributes, RawPoints, color_channel};
use crate::scan::{Tokens, parse_f64, parse_i64, show};
use crate::{parse_error, unsupported};

/// Parses an OFF file: header keyword, then `vertices faces edges` (on the keyword's line,
/// on the next line, or glued to the keyword as ModelNet writes `OFF1234 5678 0`), one vertex
/// per line, then one face per line (`n i1 .. in`, anything after the indices, such as a face
/// colour, ignored). `#` starts a comment.
pub(crate) fn parse(bytes: &[u8], name: &str) -> Result<RawMesh> {
    if bytes.is_empty() {
        return Err(parse_error(name, "empty file"));
    }
    let mut t = Tokens::new(bytes, 1, Some(b'#'), name);
    let Some(first) = t.next_token() else {
        return Err(parse_error(name, "the file holds only comments"));
    };
    let Some(keyword_len) = first.windows(3).position(|w| w == b"OFF").map(|i| i + 3) else {
        return Err(t.error(format_args!(
            "not an OFF file: it starts with `{}`, expected `OFF`",
            show(first)
        )));
    };
    let (prefix, glued) = first.split_at(keyword_len.min(first.len()));
    let prefix = prefix.strip_suffix(b"OFF").unwrap_or(prefix);
    let (colors, normals) = match prefix {
        b"" => (false, false),
        b"C" => (true, false),
        b"N" => (false, true),
        b"CN" | b"NC" => (true, true),
        b"ST" | b"STC" | b"STN" | b"STCN" | b"4" | b"n" | b"4n" => {
            return Err(unsupported(
                name,
                format!("line 1: `{}OFF` (texture or non-3D vertices)", show(prefix)),
            ));
        }
        _ => {
            return Err(t.error(format_args!("not an OFF file: unknown keyword `{}`", show(first))));
        }
    };
    let n_vertices = if glued.is_empty() {
        t.count("the vertex count")?
    } else {
        std::str::from_utf8(glued)
            .ok()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| t.error(format_args!("vertex count `{}` is not a count", show(glued))))?
    };
    let n_faces = t.count("the face count")?;
    let _edges = t.count("the edge count")?;
    t.skip_line();

    // A vertex line has at least three values and their separators.
    let mut points = RawPoints::with_capacity(
        prealloc(n_vertices, t.remaining(), 6),
        Attributes { normals, colors },
    );
    for _ in 0..n_vertices {
        let p = [
            t.f32("a vertex coordinate")?,
            t.f32("a vertex coordinate")?,
            t.f32("a vertex coordinate")?,
        ];
        let n = if normals {
            [t.f32("a vertex normal")?, t.f32("a vertex normal")?, t.f32("a vertex normal")?]
        } else {
            [0.0; 3]
        };
        let c = if colors { vertex_color(&mut t)? } else { [0; 3] };
        if !colors {
            t.skip_line();
        }
        points.push(p, n, c);
    }
    let mut triangles = Vec::with_capacity(prealloc(n_faces, t.remaining(), 6));
    let mut corners = Vec::new();
    for face in 0..n_faces {
        let n = t.count("a face's vertex count")?;
        corners.clear();
        for _ in 0..n {
            let i = t.int("a vertex index")?;
            let i = u32::try_from(i)
                .map_err(|_| t.error(format_args!("face {face}: vertex index {i} out of range")))?;
            corners.push(i);
        }
        t.skip_line();
        push_fan(&mut triangles, &corners);
    }
    Ok(RawMesh { points, triangles, has_faces: true })
}

/// The colour after a `COFF` vertex: three or four values on the same line, integers
/// 0..=255 or floats 0..1 (a value with a decimal point marks the float form).
fn vertex_color(t: &mut Tokens<'_>) -> Result<[u8; 3]> {
    let mut rgb = [0u8; 3];
    let mut values = [0f64; 3];
    let mut float = false;
    for v in &mut values {
        let token =
            t.next_in_line().ok_or_else(|| t.error("a COFF vertex needs a colour after x y z"))?;
        float |= parse_i64(token).is_none();
        *v = parse_f64(token).ok_or_else(|| {
            t.error(format_args!("expected a colour value, found `{}`", show(token)))
        })?;
    }
    for (c, v) in rgb.iter_mut().zip(values) {
        *c = color_channel(v, float);
    }
    t.skip_line();
    Ok(rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(r: Result<RawMesh>) -> String {
        r.map(|_| ()).unwrap_err().to_string()
    }

    const SQUARE: &str = "0 0 0\r\n1 0 0\r\n1 1 0\r\n0 1 0\r\n4 0 1 2 3\r\n3 0 1 2 255 0 0\r\n";

    #[test]
    fn reads_crlf_and_counts_on_the_next_line() {
        let m = parse(format!("OFF\r\n# comment\r\n4 2 0\r\n{SQUARE}").as_bytes(), "m").unwrap();
        assert_eq!(m.points.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
    }

    #[test]
    fn reads_counts_glued_to_the_keyword_modelnet_style() {
        let m = parse(format!("OFF4 2 0\n{SQUARE}").as_bytes(), "m").unwrap();
        assert_eq!(m.triangles.len(), 3);
        let m = parse(format!("OFF 4 2 0\n{SQUARE}").as_bytes(), "m").unwrap();
        assert_eq!(m.points.len(), 4);
    }

    #[test]
    fn reads_coff_colours_in_both_forms_and_noff_normals() {
        let text =
            "COFF\n3 1 0\n0 0 0 192 192 192 255 \n1 0 0 0 0 255\n0 1 0 1.0 0.5 0 1\n3 0 1 2\n";
        let m = parse(text.as_bytes(), "m").unwrap();
        let c = m.points.colors.unwrap();
        assert_eq!(c, vec![[192, 192, 192], [0, 0, 255], [255, 128, 0]]);
        let text = "NOFF\n3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n";
        assert_eq!(parse(text.as_bytes(), "m").unwrap().points.normals.unwrap()[2].z, 1.0);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(msg(parse(b"", "m")).contains("empty"));
        assert!(msg(parse(b"PLY\n3 1 0\n", "m")).contains("not an OFF file"));
        assert!(msg(parse(b"4OFF\n", "m")).contains("unsupported"));
        let e = msg(parse(b"OFF\n3 1 0\n0 0 0\n1 0 0\n", "m"));
        assert!(e.contains("line 4: unexpected end of file"), "{e}");
        let e = msg(parse(b"OFF\n1 0 0\n0 zero 0\n", "m"));
        assert!(e.contains("line 3") && e.contains("`zero`"), "{e}");
        let e = msg(parse(b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 -1\n", "m"));
        assert!(e.contains("vertex index -1"), "{e}");
        let e = msg(parse(b"OFF1000000000000 1000000000000 0\n0 0 0\n", "m"));
        assert!(e.contains("unexpected end of file"), "{e}");
        assert!(msg(parse(b"OFFx 1 0\n", "m")).contains("not a count"));
    }

    #[test]
    fn out_of_range_indices_are_caught_by_the_mesh() {
        let raw = parse(b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", "m").unwrap();
        let err = crate::TriangleMesh::from_raw(raw, "m").unwrap_err().to_string();
        assert!(err.contains("index 3 out of range"), "{err}");
    }
}
