//! Marks → an SVG document.

use std::fmt::Write as _;

use super::layout::{Anchor, Layout, Mark, TextSize};

fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn hex([r, g, b]: [u8; 3]) -> String {
    format!("#{r:02x}{g:02x}{b:02x}")
}

/// The document: a white background, then every mark in order.
pub(super) fn to_svg(layout: &Layout) -> String {
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" \
         viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
        w = layout.width,
        h = layout.height
    );
    for mark in &layout.marks {
        // Writing into a String cannot fail.
        let _ = match mark {
            Mark::Line { points, rgb, width, dash } => {
                let p: Vec<String> = points.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
                let dash = dash
                    .map(|[on, off]| format!(" stroke-dasharray=\"{on:.1} {off:.1}\""))
                    .unwrap_or_default();
                writeln!(
                    s,
                    "<polyline points=\"{}\" stroke=\"{}\" stroke-width=\"{width}\" fill=\"none\" \
                     stroke-linejoin=\"round\"{dash}/>",
                    p.join(" "),
                    hex(*rgb)
                )
            }
            Mark::Rect { x, y, w, h, rgb } => writeln!(
                s,
                "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{w:.1}\" height=\"{h:.1}\" fill=\"{}\"/>",
                hex(*rgb)
            ),
            Mark::Text { x, y, text, size, anchor, upward, rgb } => {
                let anchor = match anchor {
                    Anchor::Start => "start",
                    Anchor::Middle => "middle",
                    Anchor::End => "end",
                };
                let size = match size {
                    TextSize::Small => 11,
                    TextSize::Large => 14,
                };
                let turn = if *upward {
                    format!(" transform=\"rotate(-90 {x:.1} {y:.1})\"")
                } else {
                    String::new()
                };
                writeln!(
                    s,
                    "<text x=\"{x:.1}\" y=\"{y:.1}\" font-size=\"{size}\" text-anchor=\"{anchor}\" \
                     dominant-baseline=\"central\" fill=\"{}\"{turn}>{}</text>",
                    hex(*rgb),
                    escape(text)
                )
            }
        };
    }
    s + "</svg>\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_mark_becomes_one_element() {
        let layout = Layout {
            width: 100.0,
            height: 50.0,
            marks: vec![
                Mark::Line {
                    points: vec![(1.0, 2.0), (3.0, 4.0)],
                    rgb: [0, 114, 178],
                    width: 2.0,
                    dash: Some([6.0, 3.0]),
                },
                Mark::Rect { x: 0.0, y: 1.0, w: 2.0, h: 3.0, rgb: [255, 0, 0] },
                Mark::Text {
                    x: 5.0,
                    y: 6.0,
                    text: "a <b> & \"c\"".into(),
                    size: TextSize::Small,
                    anchor: Anchor::End,
                    upward: true,
                    rgb: [0, 0, 0],
                },
            ],
        };
        let svg = to_svg(&layout);
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
        assert!(svg.contains("points=\"1.0,2.0 3.0,4.0\" stroke=\"#0072b2\""), "{svg}");
        assert!(svg.contains("stroke-dasharray=\"6.0 3.0\""), "{svg}");
        assert!(
            svg.contains(
                "<rect x=\"0.0\" y=\"1.0\" width=\"2.0\" height=\"3.0\" fill=\"#ff0000\"/>"
            )
        );
        assert!(svg.contains("a &lt;b&gt; &amp; &quot;c&quot;</text>"));
        assert!(svg.contains("text-anchor=\"end\"") && svg.contains("rotate(-90 5.0 6.0)"));
    }
}
