//! Legacy VTK reader: the `POINTS` of an ASCII `POLYDATA` (or `UNSTRUCTURED_GRID`) dataset,
//! with `POINT_DATA` `NORMALS` when present.

use crate::error::Result;
use crate::limits::prealloc;
use crate::points::{Attributes, RawPoints};
use crate::scan::{Tokens, lines, show};
use crate::{parse_error, unsupported};

/// Parses a legacy VTK file. Cells (`VERTICES`, `POLYGONS`, ...) and attributes other than
/// point normals are skipped; parsing stops quietly at a keyword this reader does not know,
/// since everything after `POINTS` is optional for a point cloud.
pub(crate) fn parse(bytes: &[u8], name: &str) -> Result<RawPoints> {
    if bytes.is_empty() {
        return Err(parse_error(name, "empty file"));
    }
    let mut head = lines(bytes);
    let (_, magic) = head.next().unwrap_or_default();
    if !magic.trim_ascii().starts_with(b"# vtk DataFile Version") {
        return Err(parse_error(
            name,
            format!(
                "line 1: not a legacy VTK file: it starts with `{}`, expected `# vtk DataFile \
                 Version`",
                show(magic)
            ),
        ));
    }
    let _title = head.next();
    let encoding = head.next().map(|(_, l)| l.trim_ascii()).unwrap_or_default();
    if encoding.eq_ignore_ascii_case(b"BINARY") {
        return Err(unsupported(name, "line 3: binary legacy VTK"));
    }
    if !encoding.eq_ignore_ascii_case(b"ASCII") {
        return Err(parse_error(
            name,
            format!("line 3: expected `ASCII` or `BINARY`, found `{}`", show(encoding)),
        ));
    }
    // Line 4 onwards is free-form tokens; offset of line 4 = length of the first three lines.
    let body_start = nth_line_start(bytes, 3);
    let body = bytes.get(body_start..).unwrap_or_default();
    let mut t = Tokens::new(body, 4, None, name);
    if t.next_token() != Some(b"DATASET") {
        return Err(t.error("expected `DATASET`"));
    }
    match t.next_token() {
        Some(b"POLYDATA" | b"UNSTRUCTURED_GRID") => {}
        Some(other) => {
            return Err(unsupported(name, format!("line {}: DATASET {}", t.line(), show(other))));
        }
        None => return Err(t.error("expected a dataset type")),
    }
    // Field data may precede POINTS; anything but POINTS before it is unknown to us.
    if t.next_token() != Some(b"POINTS") {
        return Err(t.error("expected `POINTS`"));
    }
    let n = t.count("a point count")?;
    match t.next_token() {
        Some(ty) if is_number_type(ty) => {}
        Some(ty) => return Err(t.error(format_args!("unknown point type `{}`", show(ty)))),
        None => return Err(t.error("expected a point type")),
    }
    // Each coordinate takes at least two bytes ("0 ").
    let capacity = prealloc(n, t.remaining(), 6);
    let mut positions = Vec::with_capacity(capacity);
    for _ in 0..n {
        positions.push([t.f32("a coordinate")?, t.f32("a coordinate")?, t.f32("a coordinate")?]);
    }
    let normals = skip_to_normals(&mut t, n)?;
    let mut points = RawPoints::with_capacity(
        positions.len(),
        Attributes { normals: normals.is_some(), colors: false },
    );
    for (i, p) in positions.into_iter().enumerate() {
        let normal = normals.as_ref().and_then(|v| v.get(i).copied()).unwrap_or_default();
        points.push(p, normal, [0; 3]);
    }
    Ok(points)
}

fn nth_line_start(bytes: &[u8], n: usize) -> usize {
    bytes
        .iter()
        .enumerate()
        .filter(|&(_, &b)| b == b'\n')
        .nth(n.saturating_sub(1))
        .map_or(bytes.len(), |(i, _)| i + 1)
}

fn is_number_type(ty: &[u8]) -> bool {
    matches!(
        ty,
        b"float"
            | b"double"
            | b"int"
            | b"unsigned_int"
            | b"short"
            | b"unsigned_short"
            | b"char"
            | b"unsigned_char"
            | b"long"
            | b"unsigned_long"
            | b"vtktypeint64"
            | b"vtktypeuint64"
    )
}

/// Walks the sections after `POINTS` looking for point normals; returns them if found.
fn skip_to_normals(t: &mut Tokens<'_>, n_points: u64) -> Result<Option<Vec<[f32; 3]>>> {
    // Which attribute block we are in: point data (count n_points) or cell data.
    let mut attribute_count: Option<(u64, bool)> = None;
    while let Some(keyword) = t.next_token() {
        match keyword {
            b"VERTICES" | b"LINES" | b"POLYGONS" | b"TRIANGLE_STRIPS" | b"CELLS" => {
                let _cells = t.count("a cell count")?;
                let size = t.count("a cell list size")?;
                if t.next_token().is_some_and(|tok| tok != b"OFFSETS") {
                    // Legacy (pre-5.1) layout: `size` integers follow, the first one was just
                    // consumed.
                    skip(t, size.saturating_sub(1))?;
                } else {
                    // VTK 5.1 layout: OFFSETS and CONNECTIVITY arrays; unsupported here.
                    return Ok(None);
                }
            }
            b"CELL_TYPES" => {
                let count = t.count("a cell count")?;
                skip(t, count)?;
            }
            b"POINT_DATA" => attribute_count = Some((t.count("a point count")?, true)),
            b"CELL_DATA" => attribute_count = Some((t.count("a cell count")?, false)),
            b"NORMALS" if attribute_count.is_some() => {
                let _name = t.next_token();
                let _ty = t.next_token();
                let Some((count, is_point)) = attribute_count else {
                    return Ok(None);
                };
                if is_point && count == n_points {
                    let mut normals = Vec::with_capacity(prealloc(count, t.remaining(), 6));
                    for _ in 0..count {
                        normals.push([t.f32("a normal")?, t.f32("a normal")?, t.f32("a normal")?]);
                    }
                    return Ok(Some(normals));
                }
                skip(t, count.saturating_mul(3))?;
            }
            b"SCALARS" if attribute_count.is_some() => {
                let _name = t.next_token();
                let _ty = t.next_token();
                // The optional component count precedes LOOKUP_TABLE.
                let mut components = 1;
                let mut next = t.next_token();
                if let Some(c) = next.and_then(|tok| std::str::from_utf8(tok).ok()?.parse().ok()) {
                    components = c;
                    next = t.next_token();
                }
                if next == Some(b"LOOKUP_TABLE") {
                    let _table = t.next_token();
                    let count = attribute_count.map_or(0, |(c, _)| c);
                    skip(t, count.saturating_mul(components))?;
                } else {
                    return Ok(None);
                }
            }
            b"VECTORS" if attribute_count.is_some() => {
                let _name = t.next_token();
                let _ty = t.next_token();
                skip(t, attribute_count.map_or(0, |(c, _)| c).saturating_mul(3))?;
            }
            _ => return Ok(None),
        }
    }
    Ok(None)
}

fn skip(t: &mut Tokens<'_>, n: u64) -> Result<()> {
    // Bounded by the input: each iteration consumes a token or fails.
    for _ in 0..n {
        if t.next_token().is_none() {
            return Err(t.error("unexpected end of file inside a section"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "# vtk DataFile Version 3.0\ndata\nASCII\nDATASET POLYDATA\n";

    fn msg(r: Result<RawPoints>) -> String {
        r.map(|_| ()).unwrap_err().to_string()
    }

    #[test]
    fn reads_points_over_any_number_of_lines_and_skips_cells() {
        let text =
            format!("{HEAD}POINTS 3 float\n1 2 3 4\n5 6 \n7 8 9\nVERTICES 3 6\n1 0\n1 1\n1 2\n");
        let p = parse(text.as_bytes(), "m").unwrap();
        assert_eq!(p.len(), 3);
        assert_eq!(p.positions[1].coords.as_slice(), &[4.0, 5.0, 6.0]);
        assert!(p.normals.is_none());
    }

    #[test]
    fn reads_point_normals_after_cells_and_scalars() {
        let text = format!(
            "{HEAD}POINTS 2 double\n0 0 0 1 1 1\nPOLYGONS 1 3\n2 0 1\nPOINT_DATA 2\n\
             SCALARS s float 1\nLOOKUP_TABLE default\n0.5 0.7\nNORMALS n float\n0 0 1 1 0 0\n"
        );
        let p = parse(text.as_bytes(), "m").unwrap();
        assert_eq!(p.normals.unwrap()[1].x, 1.0);
    }

    #[test]
    fn rejects_binary_wrong_magic_and_truncation() {
        let bin = HEAD.replace("ASCII", "BINARY") + "POINTS 1 float\n";
        let err = parse(bin.as_bytes(), "m").unwrap_err();
        assert!(matches!(err, crate::Error::Unsupported { .. }), "{err}");
        assert!(msg(parse(b"ply\n", "m")).contains("not a legacy VTK file"));
        let e = msg(parse(format!("{HEAD}POINTS 2 float\n1 2 3\n4 5\n").as_bytes(), "m"));
        assert!(e.contains("line 7: unexpected end of file"), "{e}");
        let e = msg(parse(format!("{HEAD}POINTS 1 float\n1 x 3\n").as_bytes(), "m"));
        assert!(e.contains("line 6") && e.contains("`x`"), "{e}");
        let e = msg(parse(format!("{HEAD}POINTS 1000000000000 float\n1 2 3\n").as_bytes(), "m"));
        assert!(e.contains("unexpected end of file"), "{e}");
        let text = "# vtk DataFile Version 3.0\nd\nASCII\nDATASET STRUCTURED_POINTS\n";
        assert!(msg(parse(text.as_bytes(), "m")).contains("unsupported"));
    }
}
