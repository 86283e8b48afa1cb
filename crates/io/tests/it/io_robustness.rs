//! Deterministic robustness check of every parser: thousands of seeded mutations (byte and
//! bit flips, truncations, insertions, header number and keyword edits) of small valid files
//! must each give `Ok` or `Err`, never a panic, a hang or a huge allocation. The in-repo
//! complement of the cargo-fuzz targets in `fuzz/`, run by every `cargo test`.

use msreg_io::{Format, parse_cloud, parse_mesh};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;

/// Mutations per seed file.
const MUTATIONS_PER_SEED: usize = 1500;

fn ply_binary(big_endian: bool) -> Vec<u8> {
    let order = if big_endian { "big" } else { "little" };
    let mut b = format!(
        "ply\nformat binary_{order}_endian 1.0\ncomment seed\nelement vertex 3\n\
         property float x\nproperty float y\nproperty float z\nproperty uchar red\n\
         property uchar green\nproperty uchar blue\nproperty list uchar int extra\n\
         element face 1\nproperty list uchar int vertex_indices\n\
         element range_grid 2\nproperty list uchar int vertex_indices\nend_header\n"
    )
    .into_bytes();
    let f = |v: f32| {
        if big_endian { v.to_be_bytes() } else { v.to_le_bytes() }
    };
    let i = |v: i32| {
        if big_endian { v.to_be_bytes() } else { v.to_le_bytes() }
    };
    for k in 0..3 {
        b.extend_from_slice(&f(k as f32));
        b.extend_from_slice(&f(1.0));
        b.extend_from_slice(&f(-0.5 * k as f32));
        b.extend_from_slice(&[10, 20, 30, 1]);
        b.extend_from_slice(&i(k));
    }
    b.push(3);
    for k in 0..3 {
        b.extend_from_slice(&i(k));
    }
    b.extend_from_slice(&[0, 1]);
    b.extend_from_slice(&i(2));
    b
}

fn pcd_compressed() -> Vec<u8> {
    let n = 4u32;
    let mut field_major = Vec::new();
    for field in 0..4 {
        for k in 0..n {
            let v = if field == 3 {
                f32::from_bits(0x00_10_20_30 + k)
            } else {
                (k * 3 + field) as f32 * 0.25
            };
            field_major.extend_from_slice(&v.to_le_bytes());
        }
    }
    let packed = lzf::compress(&field_major).unwrap_or_else(|_| field_major.clone());
    let mut b = format!(
        "VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH {n}\n\
         HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary_compressed\n"
    )
    .into_bytes();
    b.extend_from_slice(&(packed.len() as u32).to_le_bytes());
    b.extend_from_slice(&(field_major.len() as u32).to_le_bytes());
    b.extend_from_slice(&packed);
    b
}

fn pcd_binary() -> Vec<u8> {
    let mut b = b"VERSION .7\nFIELDS normal_x x y z _ rgba\nSIZE 4 4 8 4 1 4\nTYPE F F F F U U\n\
                  COUNT 1 1 1 1 2 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n"
        .to_vec();
    for k in 0..2u8 {
        b.extend_from_slice(&1f32.to_le_bytes());
        b.extend_from_slice(&f32::from(k).to_le_bytes());
        b.extend_from_slice(&2f64.to_le_bytes());
        b.extend_from_slice(&(if k == 1 { f32::NAN } else { 3.0 }).to_le_bytes());
        b.extend_from_slice(&[0, 0]);
        b.extend_from_slice(&0xff10_2030u32.to_le_bytes());
    }
    b
}

fn seeds() -> Vec<(Format, Vec<u8>)> {
    vec![
        (
            Format::Ply,
            b"ply\r\nformat ascii 1.0\r\nobj_info x\r\nelement vertex 3\r\nproperty float x\r\n\
              property float y\r\nproperty float z\r\nproperty float nx\r\nproperty float ny\r\n\
              property float nz\r\nelement face 1\r\nproperty list uchar int vertex_index\r\n\
              element range_grid 2\r\nproperty list uchar int vertex_indices\r\nend_header\r\n\
              0 0 0 0 0 1 \r\n1 0 0 0 0 1 \r\n0 1 0 0 0 1 \r\n3 0 1 2\r\n0\r\n1 2\r\n"
                .to_vec(),
        ),
        (Format::Ply, ply_binary(false)),
        (Format::Ply, ply_binary(true)),
        (
            Format::Pcd,
            b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z normal_x normal_y normal_z rgb\n\
              SIZE 4 4 4 4 4 4 4\nTYPE F F F F F F F\nCOUNT 1 1 1 1 1 1 1\nWIDTH 3\nHEIGHT 1\n\
              VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n1 2 3 0 0 1 4.2108e-39\n\
              nan nan nan 0 0 1 0\n4 5 6 1 0 0 0\n"
                .to_vec(),
        ),
        (Format::Pcd, pcd_binary()),
        (Format::Pcd, pcd_compressed()),
        (
            Format::Xyz,
            b"x,y,z,nx,ny,nz\n-3.5 , 0.6 , -1.3 , -0.06,0.17,0.98\n1,2,3,0,0,1\n".to_vec(),
        ),
        (Format::Xyz, b"# c\n   2.6e+00   5.2e-02  -1.0e+00\n1 2 3\n\n".to_vec()),
        (
            Format::Vtk,
            b"# vtk DataFile Version 3.0\ndata\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n\
              1 2 3 4 5 6\n7 8 9\nVERTICES 3 6\n1 0\n1 1\n1 2\nPOINT_DATA 3\n\
              SCALARS s float 1\nLOOKUP_TABLE default\n1 2 3\nNORMALS n float\n\
              0 0 1 0 0 1 0 0 1\n"
                .to_vec(),
        ),
        (
            Format::Off,
            b"OFF\r\n# c\r\n4 2 0\r\n0 0 0\r\n1 0 0\r\n1 1 0\r\n0 1 0\r\n4 0 1 2 3\r\n3 0 1 2 9 9 9\r\n"
                .to_vec(),
        ),
        (Format::Off, b"OFF4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n".to_vec()),
        (
            Format::Off,
            b"COFF\n3 1 0\n0 0 0 192 192 192 255\n1 0 0 0.5 0.5 0.5 1\n0 1 0 1 2 3\n3 0 1 2\n"
                .to_vec(),
        ),
        (
            Format::Obj,
            b"# c\nv 0 0 0\nv 1 0 0 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n\
              f 1/1/1 2/1/1 3/1/1 4/1/1\nf -3//1 -2//1 -1//1\ng x\n"
                .to_vec(),
        ),
    ]
}

/// Numbers a header edit writes over an existing number.
const EVIL_NUMBERS: [&str; 7] = [
    "1000000000000",
    "18446744073709551615",
    "4294967295",
    "-1",
    "0",
    "99999999999999999999999",
    "nan",
];

/// Keyword swaps a header edit makes.
const KEYWORD_SWAPS: [(&str, &str); 8] = [
    ("ascii", "binary_little_endian"),
    ("binary_little_endian", "binary_big_endian"),
    ("float", "double"),
    ("uchar", "uint"),
    ("binary_compressed", "binary"),
    ("DATA binary", "DATA ascii"),
    ("OFF", "COFF"),
    ("F F", "U I"),
];

fn mutate(seed: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..rng.random_range(1..=3) {
        let len = b.len().max(1);
        match rng.random_range(0..7) {
            0 => {
                let i = rng.random_range(0..len);
                if let Some(x) = b.get_mut(i) {
                    *x = rng.random();
                }
            }
            1 => {
                let i = rng.random_range(0..len);
                if let Some(x) = b.get_mut(i) {
                    *x ^= 1 << rng.random_range(0..8);
                }
            }
            2 => b.truncate(rng.random_range(0..len)),
            3 => {
                let i = rng.random_range(0..=b.len());
                let junk: Vec<u8> = (0..rng.random_range(1..16)).map(|_| rng.random()).collect();
                b.splice(i..i, junk);
            }
            4 => {
                // Overwrite one run of digits with a hostile number.
                let runs: Vec<(usize, usize)> = digit_runs(&b);
                if !runs.is_empty() {
                    let (s, e) = runs[rng.random_range(0..runs.len())];
                    let evil = EVIL_NUMBERS[rng.random_range(0..EVIL_NUMBERS.len())];
                    b.splice(s..e, evil.bytes());
                }
            }
            5 => {
                let (from, to) = KEYWORD_SWAPS[rng.random_range(0..KEYWORD_SWAPS.len())];
                if let Some(i) = find(&b, from.as_bytes()) {
                    b.splice(i..i + from.len(), to.bytes());
                }
            }
            _ => {
                // Duplicate a chunk (repeated lines, repeated binary rows).
                let s = rng.random_range(0..len);
                let e = (s + rng.random_range(1..32)).min(b.len());
                if s < e {
                    let chunk = b[s..e].to_vec();
                    b.splice(e..e, chunk);
                }
            }
        }
    }
    b
}

fn digit_runs(b: &[u8]) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut start = None;
    for (i, c) in b.iter().enumerate() {
        match (c.is_ascii_digit(), start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                runs.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        runs.push((s, b.len()));
    }
    runs
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

#[test]
fn seeds_parse() {
    for (format, seed) in seeds() {
        let (cloud, _) =
            parse_cloud(&seed, format, "seed").unwrap_or_else(|e| panic!("{format}: {e}"));
        assert!(!cloud.is_empty());
        if format.carries_faces() {
            parse_mesh(&seed, format, "seed").unwrap_or_else(|e| panic!("{format}: {e}"));
        }
    }
}

#[test]
fn mutated_inputs_never_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
    let (mut ok, mut err) = (0usize, 0usize);
    for (format, seed) in seeds() {
        for _ in 0..MUTATIONS_PER_SEED {
            let input = mutate(&seed, &mut rng);
            // Every parser sees every input: a PLY read as OFF must fail cleanly too.
            for as_format in [format, Format::Ply, Format::Pcd, Format::Xyz] {
                match parse_cloud(&input, as_format, "mutant") {
                    Ok((cloud, report)) => {
                        ok += 1;
                        assert!(!cloud.is_empty());
                        assert_eq!(report.points_read, cloud.len() + report.dropped_non_finite);
                    }
                    Err(e) => {
                        err += 1;
                        assert!(e.to_string().starts_with("mutant"), "{e}");
                    }
                }
            }
            if format.carries_faces()
                && let Ok(mesh) = parse_mesh(&input, format, "mutant")
            {
                let n = mesh.vertices().len();
                assert!(mesh.triangles().iter().flatten().all(|&i| (i as usize) < n));
            }
        }
    }
    println!("mutants: {ok} parsed, {err} rejected");
    assert!(ok > 0 && err > 0);
}

#[test]
fn the_fuzz_seeds_parse() {
    let seeds = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds");
    let mut n = 0;
    for (target, format) in [
        ("ply", Format::Ply),
        ("pcd", Format::Pcd),
        ("text", Format::Xyz),
        ("vtk", Format::Vtk),
        ("off", Format::Off),
        ("obj", Format::Obj),
    ] {
        for entry in std::fs::read_dir(seeds.join(target)).unwrap() {
            let path = entry.unwrap().path();
            let bytes = std::fs::read(&path).unwrap();
            let name = path.display().to_string();
            parse_cloud(&bytes, format, &name).unwrap_or_else(|e| panic!("{e}"));
            if format.carries_faces() {
                parse_mesh(&bytes, format, &name).unwrap_or_else(|e| panic!("{e}"));
            }
            n += 1;
        }
    }
    assert!(n >= 12, "{n} seeds");
}
