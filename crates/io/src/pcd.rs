//! PCD reader (PCL's Point Cloud Data, versions .5 to 0.7): `ascii`, `binary` and
//! `binary_compressed` bodies.

use std::path::PathBuf;

use crate::error::{Error, Result};
use crate::limits::{
    LZF_MAX_EXPANSION, MAX_DECOMPRESSED_BYTES, MAX_HEADER_BYTES, MAX_HEADER_ENTRIES, checked_bytes,
    prealloc,
};
use crate::points::{Attributes, RawPoints};
use crate::scan::{lines, parse_f32, parse_f64, parse_i64, show, words};
use crate::{parse_error, unsupported};

/// The storage type of a field (`TYPE` letter and `SIZE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ty {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Ty {
    fn from_letter(letter: &str, size: usize) -> Option<Self> {
        Some(match (letter, size) {
            ("I", 1) => Self::I8,
            ("U", 1) => Self::U8,
            ("I", 2) => Self::I16,
            ("U", 2) => Self::U16,
            ("I", 4) => Self::I32,
            ("U", 4) => Self::U32,
            ("I", 8) => Self::I64,
            ("U", 8) => Self::U64,
            ("F", 4) => Self::F32,
            ("F", 8) => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::I64 | Self::U64 | Self::F64 => 8,
        }
    }

    /// Decodes a little-endian value (PCD binary is always little-endian). 64-bit integers
    /// lose precision past 2⁵³, irrelevant for coordinates.
    fn decode(self, b: &[u8]) -> Option<f64> {
        fn arr<const N: usize>(b: &[u8]) -> Option<[u8; N]> {
            b.get(..N)?.try_into().ok()
        }
        Some(match self {
            Self::I8 => f64::from(i8::from_le_bytes(arr(b)?)),
            Self::U8 => f64::from(u8::from_le_bytes(arr(b)?)),
            Self::I16 => f64::from(i16::from_le_bytes(arr(b)?)),
            Self::U16 => f64::from(u16::from_le_bytes(arr(b)?)),
            Self::I32 => f64::from(i32::from_le_bytes(arr(b)?)),
            Self::U32 => f64::from(u32::from_le_bytes(arr(b)?)),
            Self::I64 => i64::from_le_bytes(arr(b)?) as f64,
            Self::U64 => u64::from_le_bytes(arr(b)?) as f64,
            Self::F32 => f64::from(f32::from_le_bytes(arr(b)?)),
            Self::F64 => f64::from_le_bytes(arr(b)?),
        })
    }
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    ty: Ty,
    count: usize,
    /// Byte offset of the field within a row-major point.
    offset: usize,
    /// Index of the field's first value within an ascii line.
    column: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Data {
    Ascii,
    Binary,
    BinaryCompressed,
}

#[derive(Debug)]
struct Header {
    fields: Vec<Field>,
    points: u64,
    point_bytes: usize,
    values_per_point: usize,
    data: Data,
    body_offset: usize,
    body_line: usize,
}

/// Where each attribute comes from: a field index and, for colours, how to unpack it.
#[derive(Debug, Clone, Copy)]
struct Plan {
    position: [usize; 3],
    normal: Option<[usize; 3]>,
    color: Option<usize>,
}

/// Parses a PCD file. Fields may come in any order with any `COUNT` (the first value of a
/// multi-valued field is used); colours come from `rgb` (a float whose bits are
/// `0x00RRGGBB`) or `rgba` (`U4`, `0xAARRGGBB`), normals from `normal_x/y/z`.
pub(crate) fn parse(bytes: &[u8], name: &str) -> Result<RawPoints> {
    let header = parse_header(bytes, name)?;
    let plan = plan(&header, name)?;
    let body = bytes.get(header.body_offset..).unwrap_or_default();
    match header.data {
        Data::Ascii => read_ascii(body, &header, plan, name),
        Data::Binary => {
            let needed = checked_bytes(name, "points", header.points, header.point_bytes)?;
            if needed > body.len() {
                return Err(parse_error(
                    name,
                    format!(
                        "byte {}: the header declares {} points of {} bytes ({needed} bytes), \
                         but only {} bytes follow",
                        header.body_offset,
                        header.points,
                        header.point_bytes,
                        body.len()
                    ),
                ));
            }
            read_binary(body, &header, plan, Layout::RowMajor)
        }
        Data::BinaryCompressed => {
            let data = decompress(body, &header, name)?;
            read_binary(&data, &header, plan, Layout::FieldMajor)
        }
    }
}

fn parse_header(bytes: &[u8], name: &str) -> Result<Header> {
    let lines = read_header_lines(bytes, name)?;
    let header_err = |msg: String| parse_error(name, format!("header: {msg}"));
    let (fields, point_bytes, values_per_point) = lay_out_fields(&lines, &header_err)?;
    let from_grid = lines.width.zip(lines.height).and_then(|(w, h)| w.checked_mul(h));
    let points = match (lines.points, from_grid) {
        (Some(p), Some(g)) if p != g => {
            return Err(header_err(format!("POINTS {p} differs from WIDTH × HEIGHT = {g}")));
        }
        (Some(p), _) | (None, Some(p)) => p,
        (None, None) => return Err(header_err("no POINTS and no WIDTH/HEIGHT".to_owned())),
    };
    Ok(Header {
        fields,
        points,
        point_bytes,
        values_per_point,
        data: lines.data,
        body_offset: lines.body_offset,
        body_line: lines.data_line + 1,
    })
}

/// The header's lines as written, up to and including `DATA`.
struct HeaderLines {
    names: Vec<String>,
    sizes: Vec<usize>,
    types: Vec<String>,
    counts: Option<Vec<usize>>,
    width: Option<u64>,
    height: Option<u64>,
    points: Option<u64>,
    data: Data,
    /// The byte after the `DATA` line.
    body_offset: usize,
    /// The 1-based line number of `DATA`.
    data_line: usize,
}

/// Reads header lines until `DATA` (at most [`MAX_HEADER_BYTES`]), each keyword's values
/// parsed but not yet checked against each other.
fn read_header_lines(bytes: &[u8], name: &str) -> Result<HeaderLines> {
    if bytes.is_empty() {
        return Err(parse_error(name, "empty file"));
    }
    let mut h = HeaderLines {
        names: Vec::new(),
        sizes: Vec::new(),
        types: Vec::new(),
        counts: None,
        width: None,
        height: None,
        points: None,
        data: Data::Ascii,
        body_offset: 0,
        data_line: 0,
    };
    let mut pos = 0;
    let mut line_no = 0;
    loop {
        let rest = bytes.get(pos..).unwrap_or_default();
        let Some(len) = rest.iter().position(|&b| b == b'\n') else {
            return Err(parse_error(
                name,
                format!("the header ends at line {} without a `DATA` line", line_no + 1),
            ));
        };
        line_no += 1;
        pos += len + 1;
        if pos > MAX_HEADER_BYTES {
            return Err(parse_error(
                name,
                format!("no `DATA` line in the first {MAX_HEADER_BYTES} bytes"),
            ));
        }
        let line = rest.get(..len).unwrap_or_default();
        let err = |msg: String| parse_error(name, format!("line {line_no}: {msg}"));
        let mut tokens = words(line);
        let Some(keyword) = tokens.next() else {
            continue;
        };
        if keyword.first() == Some(&b'#') {
            continue;
        }
        let values: Vec<String> = tokens
            .take(MAX_HEADER_ENTRIES + 1)
            .map(|t| String::from_utf8_lossy(t).into_owned())
            .collect();
        if values.len() > MAX_HEADER_ENTRIES {
            return Err(err(format!("more than {MAX_HEADER_ENTRIES} entries")));
        }
        if header_line(&mut h, keyword, &values, line, line_no, name)? {
            h.body_offset = pos;
            h.data_line = line_no;
            return Ok(h);
        }
    }
}

/// Records one header line's `keyword` and `values` in `h`; `true` at `DATA`, the last.
fn header_line(
    h: &mut HeaderLines,
    keyword: &[u8],
    values: &[String],
    line: &[u8],
    line_no: usize,
    name: &str,
) -> Result<bool> {
    let err = |msg: String| parse_error(name, format!("line {line_no}: {msg}"));
    let numbers = |what: &str| -> Result<Vec<usize>> {
        values
            .iter()
            .map(|v| {
                v.parse::<usize>()
                    .map_err(|_| err(format!("{what} `{}` is not a count", show(v.as_bytes()))))
            })
            .collect()
    };
    let one = |what: &str| -> Result<u64> {
        match values {
            [v] => v
                .parse::<u64>()
                .map_err(|_| err(format!("{what} `{}` is not a count", show(v.as_bytes())))),
            _ => Err(err(format!("{what} needs exactly one value"))),
        }
    };
    match keyword {
        b"VERSION" | b"VIEWPOINT" => {}
        b"FIELDS" | b"COLUMNS" => h.names = values.to_vec(),
        b"SIZE" => h.sizes = numbers("SIZE")?,
        b"TYPE" => h.types = values.to_vec(),
        b"COUNT" => h.counts = Some(numbers("COUNT")?),
        b"WIDTH" => h.width = Some(one("WIDTH")?),
        b"HEIGHT" => h.height = Some(one("HEIGHT")?),
        b"POINTS" => h.points = Some(one("POINTS")?),
        b"DATA" => {
            h.data = match values.first().map(String::as_str) {
                Some("ascii") => Data::Ascii,
                Some("binary") => Data::Binary,
                Some("binary_compressed") => Data::BinaryCompressed,
                other => {
                    return Err(unsupported(
                        name,
                        format!("line {line_no}: DATA `{}`", other.unwrap_or_default()),
                    ));
                }
            };
            return Ok(true);
        }
        other => {
            return Err(err(if line_no == 1 {
                format!("not a PCD file: it starts with `{}`", show(line))
            } else {
                format!("unknown header keyword `{}`", show(other))
            }));
        }
    }
    Ok(false)
}

/// The fields with their byte offsets and value columns, the point's size in bytes and its
/// number of values: `FIELDS`, `SIZE`, `TYPE` and `COUNT` (default 1 each) must agree.
fn lay_out_fields(
    h: &HeaderLines,
    header_err: &dyn Fn(String) -> crate::Error,
) -> Result<(Vec<Field>, usize, usize)> {
    let n = h.names.len();
    if n == 0 {
        return Err(header_err("no FIELDS".to_owned()));
    }
    let counts = h.counts.clone().unwrap_or_else(|| vec![1; n]);
    if h.sizes.len() != n || h.types.len() != n || counts.len() != n {
        return Err(header_err(format!(
            "FIELDS has {n} entries but SIZE has {}, TYPE {} and COUNT {}",
            h.sizes.len(),
            h.types.len(),
            counts.len()
        )));
    }
    let mut fields = Vec::with_capacity(n);
    let (mut offset, mut column) = (0usize, 0usize);
    for (((name_i, &size), ty), &count) in h.names.iter().zip(&h.sizes).zip(&h.types).zip(&counts) {
        let ty = Ty::from_letter(ty, size).ok_or_else(|| {
            header_err(format!("field `{name_i}`: TYPE {ty} with SIZE {size} is not a PCD type"))
        })?;
        fields.push(Field { name: name_i.clone(), ty, count, offset, column });
        offset = size
            .checked_mul(count)
            .and_then(|b| offset.checked_add(b))
            .ok_or_else(|| header_err("the point size overflows".to_owned()))?;
        column = column
            .checked_add(count)
            .ok_or_else(|| header_err("the value count overflows".to_owned()))?;
    }
    Ok((fields, offset, column))
}

fn plan(header: &Header, name: &str) -> Result<Plan> {
    let find = |want: &str| header.fields.iter().position(|f| f.name == want && f.count >= 1);
    let (Some(x), Some(y), Some(z)) = (find("x"), find("y"), find("z")) else {
        return Err(parse_error(name, "header: FIELDS lacks one of x, y, z"));
    };
    let normal = match (find("normal_x"), find("normal_y"), find("normal_z")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let color = find("rgb")
        .or_else(|| find("rgba"))
        .filter(|&i| header.fields.get(i).is_some_and(|f| f.ty.size() == 4));
    Ok(Plan { position: [x, y, z], normal, color })
}

fn attributes(plan: Plan) -> Attributes {
    Attributes { normals: plan.normal.is_some(), colors: plan.color.is_some() }
}

/// The colour in a packed 32-bit `rgb`/`rgba` value.
fn unpack(bits: u32) -> [u8; 3] {
    let [_, r, g, b] = bits.to_be_bytes();
    [r, g, b]
}

fn read_ascii(body: &[u8], header: &Header, plan: Plan, name: &str) -> Result<RawPoints> {
    let mut points = RawPoints::with_capacity(
        prealloc(header.points, body.len(), header.values_per_point.saturating_mul(2)),
        attributes(plan),
    );
    let fields = &header.fields;
    let column = |i: usize| fields.get(i).map_or(0, |f| f.column);
    // Grown by the lines themselves: COUNT values are header claims.
    let mut row: Vec<&[u8]> = Vec::new();
    for (line_no, line) in lines(body) {
        if points.len() as u64 == header.points {
            break;
        }
        let line_no = line_no + header.body_line - 1;
        row.clear();
        row.extend(words(line));
        if row.is_empty() {
            continue;
        }
        let err = |msg: String| parse_error(name, format!("line {line_no}: {msg}"));
        if row.len() < header.values_per_point {
            return Err(err(format!(
                "{} values, the header declares {} per point",
                row.len(),
                header.values_per_point
            )));
        }
        let value = |i: usize| -> Result<f32> {
            let token = row.get(column(i)).copied().unwrap_or_default();
            parse_f32(token)
                .ok_or_else(|| err(format!("expected a number, found `{}`", show(token))))
        };
        let [x, y, z] = plan.position;
        let p = [value(x)?, value(y)?, value(z)?];
        let n = match plan.normal {
            Some([a, b, c]) => [value(a)?, value(b)?, value(c)?],
            None => [0.0; 3],
        };
        let c = match plan.color {
            Some(i) => {
                let token = row.get(column(i)).copied().unwrap_or_default();
                let float = fields.get(i).is_some_and(|f| f.ty == Ty::F32);
                // A float `rgb` printed as text still carries the packed bits.
                let bits = if float {
                    parse_f32(token).map(f32::to_bits)
                } else {
                    parse_i64(token)
                        .or_else(|| parse_f64(token).map(|v| v as i64))
                        .map(|v| v as u32)
                };
                unpack(bits.ok_or_else(|| {
                    err(format!("expected a packed colour, found `{}`", show(token)))
                })?)
            }
            None => [0; 3],
        };
        points.push(p, n, c);
    }
    if (points.len() as u64) < header.points {
        return Err(parse_error(
            name,
            format!(
                "the body ends after {} points, the header declares {}",
                points.len(),
                header.points
            ),
        ));
    }
    Ok(points)
}

/// How binary values are arranged.
#[derive(Debug, Clone, Copy)]
enum Layout {
    /// Point after point (`binary`).
    RowMajor,
    /// Field after field, all points' values of one field together (`binary_compressed`).
    FieldMajor,
}

/// Decodes `header.points` points from `data`, which the caller checked holds
/// `points × point_bytes` bytes.
fn read_binary(data: &[u8], header: &Header, plan: Plan, layout: Layout) -> Result<RawPoints> {
    // Checked by the caller (`points × point_bytes` bytes are present), so it fits in usize.
    let n_points = usize::try_from(header.points).unwrap_or(usize::MAX);
    let mut points = RawPoints::with_capacity(
        prealloc(header.points, data.len(), header.point_bytes),
        attributes(plan),
    );
    let fields = &header.fields;
    let start = |i: usize, k: usize| -> Option<usize> {
        let f = fields.get(i)?;
        match layout {
            Layout::RowMajor => k.checked_mul(header.point_bytes)?.checked_add(f.offset),
            Layout::FieldMajor => n_points
                .checked_mul(f.offset)?
                .checked_add(k.checked_mul(f.ty.size().checked_mul(f.count)?)?),
        }
    };
    let value = |i: usize, k: usize| -> f32 {
        let v = start(i, k).and_then(|s| {
            let f = fields.get(i)?;
            f.ty.decode(data.get(s..)?)
        });
        // Absent only if the caller's size check was wrong; NaN drops the point then.
        v.map_or(f32::NAN, |v| v as f32)
    };
    for k in 0..n_points {
        let [x, y, z] = plan.position;
        let p = [value(x, k), value(y, k), value(z, k)];
        let n = plan.normal.map_or([0.0; 3], |[a, b, c]| [value(a, k), value(b, k), value(c, k)]);
        let c = plan.color.map_or([0; 3], |i| {
            let bits = start(i, k)
                .and_then(|s| data.get(s..s.checked_add(4)?))
                .and_then(|b| b.try_into().ok())
                .map_or(0, u32::from_le_bytes);
            unpack(bits)
        });
        points.push(p, n, c);
    }
    Ok(points)
}

/// The decompressed `binary_compressed` body: `u32` compressed size, `u32` uncompressed
/// size (both little-endian), then the LZF stream.
fn decompress(body: &[u8], header: &Header, name: &str) -> Result<Vec<u8>> {
    let at = header.body_offset;
    let word = |i: usize| -> Option<u32> {
        Some(u32::from_le_bytes(body.get(i..i + 4)?.try_into().ok()?))
    };
    let (Some(packed), Some(unpacked)) = (word(0), word(4)) else {
        return Err(parse_error(
            name,
            format!("byte {at}: the compressed body is shorter than its 8-byte size header"),
        ));
    };
    let expected = checked_bytes(name, "points", header.points, header.point_bytes)?;
    if unpacked as usize != expected {
        return Err(parse_error(
            name,
            format!(
                "byte {at}: uncompressed size {unpacked} differs from {} points × {} bytes",
                header.points, header.point_bytes
            ),
        ));
    }
    let stream = body.get(8..).and_then(|s| s.get(..packed as usize)).ok_or_else(|| {
        parse_error(
            name,
            format!(
                "byte {at}: compressed size {packed} but only {} bytes follow",
                body.len().saturating_sub(8)
            ),
        )
    })?;
    let limit = u64::from(packed).saturating_mul(LZF_MAX_EXPANSION).min(MAX_DECOMPRESSED_BYTES);
    if u64::from(unpacked) > limit {
        return Err(Error::TooLarge {
            path: PathBuf::from(name),
            what: "the LZF-decompressed body",
            size: u64::from(unpacked),
            limit,
        });
    }
    if expected == 0 {
        return Ok(Vec::new());
    }
    let data = lzf::decompress(stream, expected)
        .map_err(|e| parse_error(name, format!("byte {}: corrupt LZF stream: {e}", at + 8)))?;
    if data.len() != expected {
        return Err(parse_error(
            name,
            format!(
                "byte {}: the LZF stream decompresses to {} bytes, expected {expected}",
                at + 8,
                data.len()
            ),
        ));
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(fields: &str, size: &str, ty: &str, count: &str, n: usize, data: &str) -> String {
        format!(
            "# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {ty}\nCOUNT {count}\n\
             WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
        )
    }

    fn msg(r: Result<RawPoints>) -> String {
        r.map(|_| ()).unwrap_err().to_string()
    }

    #[test]
    fn reads_ascii_with_normals_rgb_and_nan_rows() {
        let rgb = f32::from_bits(0x00ff_8001);
        let mut text = header(
            "x y z normal_x normal_y normal_z rgb",
            "4 4 4 4 4 4 4",
            "F F F F F F F",
            "1 1 1 1 1 1 1",
            3,
            "ascii",
        );
        text += &format!("1 2 3 0 0 1 {rgb:e}\n\nnan nan nan 0 0 1 0\n4 5 6 1 0 0 0\n");
        let p = parse(text.as_bytes(), "m").unwrap();
        assert_eq!(p.len(), 3);
        assert_eq!(p.colors.as_ref().unwrap()[0], [0xff, 0x80, 0x01]);
        assert_eq!(p.normals.as_ref().unwrap()[2].x, 1.0);
        let (cloud, report) = p.finish("m", crate::Format::Pcd).unwrap();
        assert_eq!((cloud.len(), report.dropped_non_finite), (2, 1));
    }

    /// Fields out of order, COUNT > 1, mixed sizes, rgba as U4.
    fn binary_points() -> (String, Vec<u8>) {
        let h = header("rgba _ z y x", "4 1 8 4 2", "U U F F I", "1 3 1 1 1", 2, "binary");
        let mut body = Vec::new();
        for (i, rgba) in [0x11_22_33_44u32, 0xaa_bb_cc_dd].into_iter().enumerate() {
            body.extend_from_slice(&rgba.to_le_bytes());
            body.extend_from_slice(&[9, 9, 9]);
            body.extend_from_slice(&(0.5f64 + i as f64).to_le_bytes());
            body.extend_from_slice(&(-1.0f32).to_le_bytes());
            body.extend_from_slice(&(-7i16).to_le_bytes());
        }
        (h, body)
    }

    #[test]
    fn reads_binary_with_fields_in_any_order() {
        let (h, body) = binary_points();
        let mut file = h.into_bytes();
        file.extend_from_slice(&body);
        let p = parse(&file, "m").unwrap();
        assert_eq!(p.positions[1].coords.as_slice(), &[-7.0, -1.0, 1.5]);
        assert_eq!(p.colors.unwrap(), vec![[0x22, 0x33, 0x44], [0xbb, 0xcc, 0xdd]]);
        let e = msg(parse(&file[..file.len() - 1], "m"));
        assert!(e.contains("only 41 bytes follow"), "{e}");
    }

    #[test]
    fn reads_binary_compressed_field_major() {
        let (h, row_major) = binary_points();
        let h = h.replace("DATA binary", "DATA binary_compressed");
        // Transpose to field-major: all rgba, all padding, all z, all y, all x.
        let sizes = [4, 3, 8, 4, 2];
        let mut field_major = Vec::new();
        let mut offset = 0;
        for s in sizes {
            for k in 0..2 {
                let start = k * 21 + offset;
                field_major.extend_from_slice(&row_major[start..start + s]);
            }
            offset += s;
        }
        let packed = lzf::compress(&field_major).unwrap();
        let mut file = h.into_bytes();
        file.extend_from_slice(&(packed.len() as u32).to_le_bytes());
        file.extend_from_slice(&(field_major.len() as u32).to_le_bytes());
        file.extend_from_slice(&packed);
        let p = parse(&file, "m").unwrap();
        assert_eq!(p.positions[0].coords.as_slice(), &[-7.0, -1.0, 0.5]);
        assert_eq!(p.colors.unwrap()[1], [0xbb, 0xcc, 0xdd]);
        // A corrupt stream, and one that lies about its sizes.
        let n = file.len();
        let mut bad = file.clone();
        bad.truncate(n - 3);
        assert!(parse(&bad, "m").is_err());
        let mut bad = file.clone();
        let at = n - packed.len() - 4;
        bad[at..at + 4].copy_from_slice(&1_000_000u32.to_le_bytes());
        assert!(msg(parse(&bad, "m")).contains("differs from 2 points"));
    }

    #[test]
    fn rejects_a_compressed_size_that_cannot_expand_that_far() {
        let mut file = header("x y z", "4 4 4", "F F F", "1 1 1", 100_000_000, "binary_compressed")
            .into_bytes();
        file.extend_from_slice(&4u32.to_le_bytes());
        file.extend_from_slice(&1_200_000_000u32.to_le_bytes());
        file.extend_from_slice(&[0, 0, 0, 0]);
        let err = parse(&file, "m").unwrap_err();
        assert!(matches!(err, Error::TooLarge { .. }), "{err}");
    }

    #[test]
    fn rejects_huge_counts_and_truncation() {
        let file = header("x y z", "4 4 4", "F F F", "1 1 1", 1_000_000_000_000, "binary") + "0123";
        let e = msg(parse(file.as_bytes(), "m"));
        assert!(e.contains("declares 1000000000000 points"), "{e}");
        let file =
            header("x y z", "4 4 4", "F F F", "1 1 1", 1_000_000_000_000, "ascii") + "1 2 3\n";
        let e = msg(parse(file.as_bytes(), "m"));
        assert!(e.contains("ends after 1 points"), "{e}");
        let file = header("x y z", "4 4 4", "F F F", "1 1 1", 2, "ascii") + "1 2 3\n4 5\n";
        let e = msg(parse(file.as_bytes(), "m"));
        assert!(e.contains("line 13: 2 values"), "{e}");
    }

    #[test]
    fn rejects_bad_headers() {
        assert!(msg(parse(b"", "m")).contains("empty"));
        assert!(msg(parse(b"PLY\nDATA ascii\n", "m")).contains("not a PCD file"));
        let e = msg(parse(header("x y z", "4 4 4", "F F Q", "1 1 1", 1, "ascii").as_bytes(), "m"));
        assert!(e.contains("TYPE Q with SIZE 4"), "{e}");
        let e = msg(parse(header("x y z", "4 4", "F F F", "1 1 1", 1, "ascii").as_bytes(), "m"));
        assert!(e.contains("SIZE has 2"), "{e}");
        let e = msg(parse(header("x y", "4 4", "F F", "1 1", 1, "ascii").as_bytes(), "m"));
        assert!(e.contains("lacks one of x, y, z"), "{e}");
        let e = msg(parse(header("x y z", "4 4 4", "F F F", "1 1 1", 1, "lzma").as_bytes(), "m"));
        assert!(e.contains("unsupported"), "{e}");
        let file =
            header("x y z", "4 4 4", "F F F", "1 1 1", 1, "ascii").replace("POINTS 1", "POINTS 2");
        assert!(msg(parse(file.as_bytes(), "m")).contains("WIDTH × HEIGHT"));
        let file = header("x y z", "4 4 4", "F F F", "1 1 1", 1, "ascii") + "1 two 3\n";
        assert!(msg(parse(file.as_bytes(), "m")).contains("`two`"));
    }
}
