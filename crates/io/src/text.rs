//! Delimited text clouds (`.xyz`, `.txt`, `.csv`, `.pts`): one point per line.

use crate::error::Result;
use crate::parse_error;
use crate::points::{Attributes, RawPoints, color_channel};
use crate::scan::{is_space, lines, parse_f32, parse_f64, parse_i64, show};

/// Which column holds each attribute.
#[derive(Debug, Clone, Copy)]
struct Columns {
    position: [usize; 3],
    normal: Option<[usize; 3]>,
    color: Option<[usize; 3]>,
}

impl Columns {
    /// Fewest values a line must have.
    fn needed(&self) -> usize {
        let all = self
            .position
            .iter()
            .chain(self.normal.iter().flatten())
            .chain(self.color.iter().flatten());
        all.max().map_or(0, |&m| m + 1)
    }
}

/// Whether `b` separates values: whitespace, `,` or `;` (so `1 , 2` and `1,2` both work).
fn is_separator(b: u8) -> bool {
    is_space(b) || b == b',' || b == b';'
}

fn values(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|&b| is_separator(b)).filter(|t| !t.is_empty())
}

/// Parses delimited text. Blank lines and lines starting with `#` are skipped. A first line
/// with a non-numeric value is a header naming the columns (`x y z`, `nx`/`normal_x`...,
/// `red`/`r`...; case-insensitive, quotes ignored); without one, the first three columns are
/// x y z and a six-column file is x y z nx ny nz. A first line holding a single integer (the
/// point count of `.pts` files) is skipped. Named colour columns are 0..=255. Runs of
/// separators count as one, so empty fields (`1,,2`) are not supported.
pub(crate) fn parse(bytes: &[u8], name: &str) -> Result<RawPoints> {
    if bytes.is_empty() {
        return Err(parse_error(name, "empty file"));
    }
    let mut content = lines(bytes).filter(|(_, line)| {
        let mut words = values(line);
        words.next().is_some_and(|first| first.first() != Some(&b'#'))
    });
    let Some((first_no, first)) = content.next() else {
        return Err(parse_error(name, "the file holds no point"));
    };
    let numeric = |t: &[u8]| parse_f64(t).is_some();
    let mut pending = None;
    let columns = if values(first).all(numeric) {
        let n = values(first).count();
        let single_count = n == 1 && parse_i64(first.trim_ascii()).is_some();
        if !single_count {
            pending = Some((first_no, first));
        }
        match n {
            // A lone count line: the layout comes from the next line.
            1 if single_count => match content.next() {
                Some((no, line)) => {
                    pending = Some((no, line));
                    positional(values(line).count())
                }
                None => return Err(parse_error(name, "the file holds no point")),
            },
            n => positional(n),
        }
    } else {
        from_header(first).ok_or_else(|| {
            parse_error(name, format!("line {first_no}: the header names no x, y and z columns"))
        })?
    };
    let needed = columns.needed();
    let newlines = bytes.iter().filter(|&&b| b == b'\n').count() + 1;
    let mut points = RawPoints::with_capacity(
        newlines,
        Attributes { normals: columns.normal.is_some(), colors: columns.color.is_some() },
    );
    let mut row: Vec<&[u8]> = Vec::with_capacity(needed);
    for (line_no, line) in pending.into_iter().chain(content) {
        row.clear();
        row.extend(values(line));
        let err = |msg: String| parse_error(name, format!("line {line_no}: {msg}"));
        if row.len() < needed {
            return Err(err(format!("{} values, expected at least {needed}", row.len())));
        }
        let value = |i: usize| -> Result<f32> {
            let token = row.get(i).copied().unwrap_or_default();
            parse_f32(token)
                .ok_or_else(|| err(format!("expected a number, found `{}`", show(token))))
        };
        let [x, y, z] = columns.position;
        let p = [value(x)?, value(y)?, value(z)?];
        let n = match columns.normal {
            Some([a, b, c]) => [value(a)?, value(b)?, value(c)?],
            None => [0.0; 3],
        };
        let c = match columns.color {
            Some([r, g, b]) => {
                [r, g, b].map(|i| value(i).map(|v| color_channel(f64::from(v), false)))
            }
            None => [Ok(0), Ok(0), Ok(0)],
        };
        let [r, g, b] = c;
        points.push(p, n, [r?, g?, b?]);
    }
    Ok(points)
}

fn positional(n_columns: usize) -> Columns {
    Columns { position: [0, 1, 2], normal: (n_columns == 6).then_some([3, 4, 5]), color: None }
}

fn from_header(line: &[u8]) -> Option<Columns> {
    let names: Vec<String> = values(line)
        .map(|t| {
            String::from_utf8_lossy(t).trim_matches(|c| c == '"' || c == '\'').to_ascii_lowercase()
        })
        .collect();
    let find = |options: &[&str]| names.iter().position(|n| options.contains(&n.as_str()));
    let three = |a: &[&str], b: &[&str], c: &[&str]| Some([find(a)?, find(b)?, find(c)?]);
    Some(Columns {
        position: three(&["x"], &["y"], &["z"])?,
        normal: three(
            &["nx", "normal_x", "n_x"],
            &["ny", "normal_y", "n_y"],
            &["nz", "normal_z", "n_z"],
        ),
        color: three(&["red", "r"], &["green", "g"], &["blue", "b"]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(r: Result<RawPoints>) -> String {
        r.map(|_| ()).unwrap_err().to_string()
    }

    #[test]
    fn reads_csv_with_a_header_and_padded_commas() {
        let text = b"x,y,z,nx,ny,nz\n-3.5 , 0.5 , -1 , 0,0,1\r\n\n# note\n1,2,3,1,0,0\n";
        let p = parse(text, "m").unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p.positions[0].coords.as_slice(), &[-3.5, 0.5, -1.0]);
        assert_eq!(p.normals.unwrap()[1].x, 1.0);
    }

    #[test]
    fn header_columns_may_come_in_any_order() {
        let text = b"\"Z\" \"intensity\" \"X\" \"Y\" normal_x normal_y normal_z red green blue\n\
                     3 0.1 1 2 0 0 1 255 0 10\n";
        let p = parse(text, "m").unwrap();
        assert_eq!(p.positions[0].coords.as_slice(), &[1.0, 2.0, 3.0]);
        assert_eq!(p.normals.unwrap()[0].z, 1.0);
        assert_eq!(p.colors.unwrap()[0], [255, 0, 10]);
    }

    #[test]
    fn without_header_six_columns_are_normals() {
        let p = parse(b"   2.6e+00   5.2e-02  -1.0e+00\n1 2 3\n", "m").unwrap();
        assert_eq!(p.len(), 2);
        assert!(p.normals.is_none());
        let p = parse(b"1 2 3 0 0 1\n", "m").unwrap();
        assert_eq!(p.normals.unwrap()[0].z, 1.0);
        let p = parse(b"1 2 3 7 8 9 10\n", "m").unwrap();
        assert!(p.normals.is_none());
    }

    #[test]
    fn skips_a_pts_count_line() {
        let p = parse(b"2\n1 2 3 50 1 2 3\n4 5 6 50 1 2 3\n", "m").unwrap();
        assert_eq!(p.len(), 2);
    }

    #[test]
    fn reports_bad_lines_with_their_number() {
        let e = msg(parse(b"1 2 3\n4 5\n", "m"));
        assert!(e.contains("line 2: 2 values, expected at least 3"), "{e}");
        let e = msg(parse(b"x y z\n1 2 3\n4 oops 6\n", "m"));
        assert!(e.contains("line 3") && e.contains("`oops`"), "{e}");
        let e = msg(parse(b"a b c\n1 2 3\n", "m"));
        assert!(e.contains("line 1: the header names no x"), "{e}");
        assert!(msg(parse(b"", "m")).contains("empty"));
        assert!(msg(parse(b"# only a comment\n\n", "m")).contains("no point"));
        assert!(msg(parse(b"12\n", "m")).contains("no point"));
    }

    #[test]
    fn nan_values_are_kept_for_the_caller_to_drop() {
        let p = parse(b"nan 0 0\n1 inf 0\n1 1 1\n", "m").unwrap();
        assert_eq!(p.len(), 3);
    }
}
