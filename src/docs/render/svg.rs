//! The report's plots as inline SVG (no scripts, no inline style).

use super::esc;
use std::fmt::Write;

const W: f64 = 560.0;

const H: f64 = 200.0;

const PAD: f64 = 40.0;

/// The opening of a figure: the SVG element, labelled by `title`.
fn figure(title: &str) -> String {
    format!(
        "<figure><svg viewBox=\"0 0 {W} {H}\" width=\"{W}\" height=\"{H}\" role=\"img\" aria-label=\"{}\">",
        esc(title)
    )
}

/// The two axes and the labels of the range `lo..hi` (powers of ten when `log`).
fn axes(lo: f64, hi: f64, log: bool, out: &mut String) {
    let _ = write!(
        out,
        "<line x1=\"{PAD}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#888\"/>",
        H - PAD,
        W - PAD,
        H - PAD
    );
    let _ = write!(
        out,
        "<line x1=\"{PAD}\" y1=\"{PAD}\" x2=\"{PAD}\" y2=\"{}\" stroke=\"#888\"/>",
        H - PAD
    );
    let label = |v: f64| {
        if log {
            tick(10f64.powf(v))
        } else {
            format!("{v:.3}")
        }
    };
    let _ = write!(
        out,
        "<text x=\"2\" y=\"{}\" font-size=\"10\">{}</text>",
        PAD,
        label(hi)
    );
    let _ = write!(
        out,
        "<text x=\"2\" y=\"{}\" font-size=\"10\">{}</text>",
        H - PAD,
        label(lo)
    );
}

/// A log axis' tick: the value itself with two significant digits (`0.12`, `3.4`, `250`),
/// in exponent form outside 0.001..10 000 (`4.2e-5`), so two ticks never read alike.
fn tick(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let exp = v.abs().log10().floor();
    if (-3.0..4.0).contains(&exp) {
        let decimals = (1.0 - exp).max(0.0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.1e}")
    }
}

/// Decades a log plot shows below its largest value: an exact zero (a residual of 1e-300)
/// would otherwise squash every other value against the top.
const LOG_DECADES: f64 = 6.0;

/// A polyline plot of one or two series; `log` plots log10 of positive values.
pub fn svg_lines(title: &str, series: &[(&str, &str, Vec<f64>)], log: bool) -> String {
    let tr = |v: f64| if log { v.max(1e-300).log10() } else { v };
    let all: Vec<f64> = series
        .iter()
        .flat_map(|s| s.2.iter().map(|v| tr(*v)))
        .filter(|v| v.is_finite())
        .collect();
    let n = series.iter().map(|s| s.2.len()).max().unwrap_or(0);
    let mut out = figure(title);
    if all.is_empty() || n == 0 {
        out += "<text x=\"20\" y=\"100\">no data</text></svg></figure>";
        return out;
    }
    let (lo, hi) = all
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let lo = if log { lo.max(hi - LOG_DECADES) } else { lo };
    let span = if hi > lo { hi - lo } else { 1.0 };
    let x = |i: usize| PAD + (W - 2.0 * PAD) * i as f64 / (n.max(2) - 1) as f64;
    let y = |v: f64| H - PAD + -(H - 2.0 * PAD) * (tr(v).max(lo) - lo) / span;
    axes(lo, hi, log, &mut out);
    for (name, colour, vals) in series {
        let pts: Vec<String> = vals
            .iter()
            .enumerate()
            .filter(|(_, v)| tr(**v).is_finite())
            .map(|(i, v)| format!("{:.1},{:.1}", x(i), y(*v)))
            .collect();
        let _ = write!(
            out,
            "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\" points=\"{}\"><title>{}</title></polyline>",
            pts.join(" "),
            esc(name)
        );
    }
    let legend: Vec<String> = series
        .iter()
        .map(|(n, c, _)| format!("<tspan fill=\"{c}\">■ {}</tspan>", esc(n)))
        .collect();
    let _ = write!(
        out,
        "<text x=\"{PAD}\" y=\"16\" font-size=\"12\">{} {}</text></svg><figcaption>{}</figcaption></figure>",
        esc(title),
        legend.join(" "),
        esc(title)
    );
    out
}

/// A bar chart of labelled values (log scale), marking `flagged` bars.
pub fn svg_bars(title: &str, bars: &[(String, f64, bool)]) -> String {
    let mut out = figure(title);
    let vals: Vec<f64> = bars.iter().map(|b| b.1.max(1e-12).log10()).collect();
    let lo = vals.iter().cloned().fold(f64::INFINITY, f64::min).min(-6.0);
    let hi = vals
        .iter()
        .cloned()
        .fold(f64::NEG_INFINITY, f64::max)
        .max(lo + 1.0);
    let bw = (W - 2.0 * PAD) / bars.len().max(1) as f64;
    for (i, (name, _, flagged)) in bars.iter().enumerate() {
        let h = (H - 2.0 * PAD) * (vals[i] - lo) / (hi - lo);
        let colour = if *flagged { "#c0392b" } else { "#2e86c1" };
        let x = PAD + bw * i as f64;
        let _ = write!(
            out,
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{colour}\"><title>{}: {:.3e}</title></rect>",
            x + 2.0,
            H - PAD - h,
            bw - 4.0,
            h,
            esc(name),
            bars[i].1
        );
        let _ = write!(
            out,
            "<text x=\"{:.1}\" y=\"{}\" font-size=\"9\" transform=\"rotate(45 {:.1} {})\">{}</text>",
            x + 4.0,
            H - PAD + 10.0,
            x + 4.0,
            H - PAD + 10.0,
            esc(name)
        );
    }
    let _ = write!(
        out,
        "<text x=\"{PAD}\" y=\"16\" font-size=\"12\">{} (log10 scale)</text></svg><figcaption>{}</figcaption></figure>",
        esc(title),
        esc(title)
    );
    out
}

/// A small scatter plot (one of several side by side): `ys` (mm) against `xs`, with the
/// ranges' ends as ticks and `x_label` under the axis.
pub fn svg_scatter(title: &str, xs: &[f64], ys: &[f64], x_label: &str) -> String {
    const SW: f64 = 260.0;
    const SH: f64 = 170.0;
    const SP: f64 = 34.0;
    let mut out = format!(
        "<figure class=\"small\"><svg viewBox=\"0 0 {SW} {SH}\" width=\"{SW}\" height=\"{SH}\" role=\"img\" aria-label=\"{}\">",
        esc(title)
    );
    let finite = |v: &&f64| v.is_finite();
    let range = |v: &[f64]| {
        v.iter()
            .filter(finite)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(*x), b.max(*x))
            })
    };
    let ((x0, x1), (y0, y1)) = (range(xs), range(ys));
    if !(x0.is_finite() && y0.is_finite()) {
        out += "<text x=\"20\" y=\"80\">no data</text></svg></figure>";
        return out;
    }
    let (y0, y1) = (y0.min(0.0), if y1 > y0 { y1 } else { y0 + 1.0 });
    let xspan = if x1 > x0 { x1 - x0 } else { 1.0 };
    let px = |x: f64| SP + (SW - 1.5 * SP) * (x - x0) / xspan;
    let py = |y: f64| SH - SP - (SH - 1.8 * SP) * (y - y0) / (y1 - y0);
    let _ = write!(
        out,
        "<line x1=\"{SP}\" y1=\"{b}\" x2=\"{r}\" y2=\"{b}\" stroke=\"#888\"/><line x1=\"{SP}\" y1=\"{t}\" x2=\"{SP}\" y2=\"{b}\" stroke=\"#888\"/>",
        b = SH - SP,
        r = SW - 0.5 * SP,
        t = 0.8 * SP
    );
    for (x, y) in xs
        .iter()
        .zip(ys)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
    {
        let _ = write!(
            out,
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"1.6\" fill=\"#2e86c1\"/>",
            px(*x),
            py(*y)
        );
    }
    let _ = write!(
        out,
        "<text x=\"2\" y=\"{:.0}\" font-size=\"9\">{}</text><text x=\"2\" y=\"{:.0}\" font-size=\"9\">{}</text>\
         <text x=\"{SP}\" y=\"{:.0}\" font-size=\"9\">{}</text><text x=\"{:.0}\" y=\"{:.0}\" font-size=\"9\" text-anchor=\"end\">{}</text>\
         <text x=\"{:.0}\" y=\"{:.0}\" font-size=\"9\" text-anchor=\"middle\">{}</text>\
         <text x=\"{SP}\" y=\"12\" font-size=\"10\">{}</text></svg></figure>",
        0.8 * SP + 4.0,
        tick(y1),
        SH - SP,
        tick(y0),
        SH - SP + 12.0,
        tick(x0),
        SW - 0.5 * SP,
        SH - SP + 12.0,
        tick(x1),
        SW / 2.0,
        SH - 6.0,
        esc(x_label),
        esc(title)
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_within_one_decade_read_apart() {
        assert_eq!(tick(0.1234), "0.12");
        assert_eq!(tick(0.25), "0.25");
        assert_eq!(tick(3.456), "3.5");
        assert_eq!(tick(250.0), "250");
        assert_eq!(tick(4.2e-5), "4.2e-5");
        let svg = svg_lines("c", &[("cost", "#000", vec![0.25, 0.13, 0.12])], true);
        assert!(svg.contains(">0.25<") && svg.contains(">0.12<"), "{svg}");
        // An exact zero does not stretch the axis to 1e-300.
        let svg = svg_lines("r", &[("r", "#000", vec![1.0, 0.0, 0.5])], true);
        assert!(svg.contains(">1.0e-6<") && !svg.contains("e-300"), "{svg}");
    }
}
