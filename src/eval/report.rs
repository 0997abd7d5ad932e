//! The evaluation report: one static `index.html` with PNG files beside it.
//!
//! Contract: the page opens from disk in any browser, with no server and nothing
//! fetched from elsewhere (inline CSS; every image is a relative link to a PNG in
//! the same folder). A few lines of inline script, run on the `load` event, record
//! on `<body>` how many images decoded (`data-images-total`, `data-images-decoded`,
//! `data-images-failed` with the failed names) and show a warning when one did not;
//! the page reads the same without script. All text is HTML-escaped.

use crate::support::output::write_atomically;
use crate::{Error, Result};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// One piece of a section.
#[derive(Clone, Debug)]
pub enum Block {
    /// A paragraph of text.
    Paragraph(String),
    /// A PNG beside the page with its caption.
    Figure {
        /// File name relative to the report folder.
        source: String,
        /// Caption (also the image's alternative text).
        caption: String,
    },
    /// A table.
    Table {
        /// Caption above the table.
        caption: String,
        /// Column headings.
        header: Vec<String>,
        /// Rows of cells.
        rows: Vec<Vec<String>>,
    },
    /// Preformatted text (commands, versions, effect plans).
    Code(String),
}

/// A titled section.
#[derive(Clone, Debug)]
pub struct Section {
    /// Heading.
    pub title: String,
    /// Content, in order.
    pub blocks: Vec<Block>,
}

/// The whole report.
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// Page title.
    pub title: String,
    /// Sections in order.
    pub sections: Vec<Section>,
}

/// Escape `&`, `<`, `>`, `"` and `'`.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

const STYLE: &str = "body{font-family:system-ui,-apple-system,'DejaVu Sans',sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}\
h1{font-size:1.7em}h2{margin-top:2em;border-bottom:1px solid #ccc;padding-bottom:.2em}\
figure{margin:1.2em 0}figure img{max-width:100%;image-rendering:pixelated;border:1px solid #ddd}\
figcaption{font-size:.92em;color:#444;margin-top:.3em}\
table{border-collapse:collapse;margin:1em 0;font-size:.93em}caption{text-align:left;font-weight:600;padding-bottom:.3em}\
td,th{border:1px solid #ccc;padding:.25em .6em;text-align:right}th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}\
pre{background:#f6f6f6;padding:.8em;overflow-x:auto;font-size:.88em}\
#image-warning{display:none;background:#fee;border:1px solid #c00;padding:.6em}";

const SCRIPT: &str = "window.addEventListener('load',function(){var imgs=document.images,ok=0,bad=[];\
for(var i=0;i<imgs.length;i++){var m=imgs[i];if(m.complete&&m.naturalWidth>0){ok++;}else{bad.push(m.getAttribute('src'));}}\
var b=document.body;b.setAttribute('data-images-total',String(imgs.length));b.setAttribute('data-images-decoded',String(ok));\
b.setAttribute('data-images-failed',bad.join(' '));if(bad.length){var w=document.getElementById('image-warning');\
w.textContent='Images that did not load: '+bad.join(', ');w.style.display='block';}});";

impl Report {
    /// A report titled `title`.
    pub fn new(title: impl Into<String>) -> Self {
        Report {
            title: title.into(),
            sections: Vec::new(),
        }
    }

    /// Append a section and return it for filling.
    pub fn section(&mut self, title: impl Into<String>) -> &mut Vec<Block> {
        self.sections.push(Section {
            title: title.into(),
            blocks: Vec::new(),
        });
        &mut self.sections.last_mut().expect("just pushed").blocks
    }

    /// Every image file the page links to.
    pub fn images(&self) -> Vec<&str> {
        self.sections
            .iter()
            .flat_map(|s| s.blocks.iter())
            .filter_map(|b| match b {
                Block::Figure { source, .. } => Some(source.as_str()),
                _ => None,
            })
            .collect()
    }

    /// The page as HTML.
    pub fn to_html(&self) -> String {
        let mut html = String::new();
        let _ = write!(
            html,
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>{}</h1>\n<div id=\"image-warning\"></div>\n<nav><ul>\n",
            escape(&self.title),
            escape(&self.title)
        );
        for (index, section) in self.sections.iter().enumerate() {
            let _ = writeln!(
                html,
                "<li><a href=\"#s{index}\">{}</a></li>",
                escape(&section.title)
            );
        }
        html.push_str("</ul></nav>\n");
        for (index, section) in self.sections.iter().enumerate() {
            let _ = writeln!(
                html,
                "<section id=\"s{index}\">\n<h2>{}</h2>",
                escape(&section.title)
            );
            for block in &section.blocks {
                match block {
                    Block::Paragraph(text) => {
                        let _ = writeln!(html, "<p>{}</p>", escape(text));
                    }
                    Block::Figure { source, caption } => {
                        let _ = writeln!(
                            html,
                            "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
                            escape(source),
                            escape(caption),
                            escape(caption)
                        );
                    }
                    Block::Table {
                        caption,
                        header,
                        rows,
                    } => {
                        let _ = write!(html, "<table><caption>{}</caption>\n<tr>", escape(caption));
                        for cell in header {
                            let _ = write!(html, "<th>{}</th>", escape(cell));
                        }
                        html.push_str("</tr>\n");
                        for row in rows {
                            html.push_str("<tr>");
                            for cell in row {
                                let _ = write!(html, "<td>{}</td>", escape(cell));
                            }
                            html.push_str("</tr>\n");
                        }
                        html.push_str("</table>\n");
                    }
                    Block::Code(text) => {
                        let _ = writeln!(html, "<pre>{}</pre>", escape(text));
                    }
                }
            }
            html.push_str("</section>\n");
        }
        let _ = write!(html, "<script>{SCRIPT}</script>\n</body>\n</html>\n");
        html
    }

    /// Write `dir/index.html` atomically after checking that every linked image
    /// exists in `dir`; returns the page's path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        for image in self.images() {
            if !dir.join(image).is_file() {
                return Err(Error::runtime(format!(
                    "report links {image}, which is not in {}",
                    dir.display()
                )));
            }
        }
        let path = dir.join("index.html");
        let html = self.to_html();
        write_atomically(&path, |file| {
            file.write_all(html.as_bytes())
                .map_err(|e| Error::in_file(&path, format!("cannot write: {e}")))
        })?;
        Ok(path)
    }
}

/// Format a fraction as a percentage with two decimals.
pub fn percent(value: f64) -> String {
    format!("{:.2} %", 100.0 * value)
}

/// Format a number for a table: 4 significant digits, scientific when tiny.
pub fn number(value: f64) -> String {
    if !value.is_finite() {
        return "–".into();
    }
    if value == 0.0 {
        return "0".into();
    }
    let magnitude = value.abs();
    if !(1e-3..1e5).contains(&magnitude) {
        format!("{value:.3e}")
    } else {
        let decimals = (3 - magnitude.log10().floor() as i32).clamp(0, 6) as usize;
        format!("{value:.decimals$}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped_everywhere() {
        let mut report = Report::new("a <b> & 'c'");
        report.section("<script>").push(Block::Table {
            caption: "\"q\"".into(),
            header: vec!["<h>".into()],
            rows: vec![vec!["x&y".into()]],
        });
        let html = report.to_html();
        assert!(html.contains("a &lt;b&gt; &amp; &#39;c&#39;"));
        assert!(html.contains("<h2>&lt;script&gt;</h2>"));
        assert!(html.contains("<td>x&amp;y</td>"));
        assert!(!html.contains("<h>"));
        assert_eq!(html.matches("<script>").count(), 1);
    }

    #[test]
    fn writing_refuses_a_missing_image_and_leaves_no_page() {
        let dir = tempfile::tempdir().unwrap();
        let mut report = Report::new("r");
        report.section("s").push(Block::Figure {
            source: "missing.png".into(),
            caption: "c".into(),
        });
        assert!(report.write(dir.path()).is_err());
        assert!(!dir.path().join("index.html").exists());
    }

    #[test]
    fn numbers_keep_four_significant_digits() {
        assert_eq!(number(0.98765), "0.9877");
        assert_eq!(number(12.3456), "12.35");
        assert_eq!(number(1234.5), "1234");
        assert_eq!(number(0.0), "0");
        assert_eq!(number(2.5e-5), "2.500e-5");
        assert_eq!(number(f64::NAN), "–");
    }
}
