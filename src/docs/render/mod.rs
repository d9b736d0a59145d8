//! The documents rendered for people: `text` (the CLI's tables), `html` (the printable report)
//! and `svg` (its plots).

pub mod html;
mod orientation;
pub mod svg;
pub mod text;
pub mod verdict;

/// Text escaped for HTML and SVG (element content and attribute values).
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
