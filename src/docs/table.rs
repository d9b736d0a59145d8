//! The tables of a result, built once from its documents as rows of cells; `render::text` (the
//! CLI's tables) and `render::html` (the report) only format them. A cell holds a value and
//! the precision the report gives it; a row may carry a flag. The validation's statistics are
//! rows of their own (`Stat`), nominal against calibrated with the improvement, from which the
//! report and the CLI's summary each show the ones they name. Units: mm and degrees.

use super::{
    AutoDoc, CalibratedRobot, ErrorStatsDoc, FirstFit, ImprovementDoc, Stage1Doc, Stage2Doc,
    TestStatsDoc, ValidationDoc,
};

/// One cell of a table.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    Text(String),
    /// A parameter in its unit (`a1` in `mm`).
    Param {
        name: String,
        unit: String,
    },
    /// A count, an index or a file line.
    Count(u64),
    /// A number and the decimals the report shows; none, or not finite, is shown as a dash.
    Num(Option<f64>, usize),
    Blank,
}

impl Cell {
    fn num(v: f64, digits: usize) -> Cell {
        Cell::Num(Some(v), digits)
    }

    fn param(name: &str, unit: &str) -> Cell {
        Cell::Param {
            name: name.into(),
            unit: unit.into(),
        }
    }

    /// `text` where `on`, else blank.
    fn text_if(on: bool, text: &str) -> Cell {
        if on {
            Cell::Text(text.into())
        } else {
            Cell::Blank
        }
    }
}

/// What a row is marked as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flag {
    /// The candidate `model: auto` chose.
    Chosen,
    /// A parameter the Stage 1 variance test flags.
    Flagged,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub cells: Vec<Cell>,
    pub flag: Option<Flag>,
}

impl Row {
    fn new(cells: Vec<Cell>) -> Row {
        Row { cells, flag: None }
    }

    fn flagged(self, on: bool, flag: Flag) -> Row {
        Row {
            flag: on.then_some(flag),
            ..self
        }
    }
}

/// A table: its name (the report's element id, where it has one), column headings and rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub name: Option<&'static str>,
    pub header: &'static [&'static str],
    pub rows: Vec<Row>,
}

impl Table {
    fn new(header: &'static [&'static str], rows: impl Iterator<Item = Row>) -> Table {
        Table {
            name: None,
            header,
            rows: rows.collect(),
        }
    }

    fn named(self, name: &'static str) -> Table {
        Table {
            name: Some(name),
            ..self
        }
    }
}

/// Stage 2: each estimate against its nominal value, with its standard error.
pub fn estimates(d: &Stage2Doc) -> Table {
    let rows = d.parameters.iter().map(|p| {
        Row::new(vec![
            Cell::param(&p.name, &p.unit),
            Cell::num(p.nominal, 3),
            Cell::num(p.estimate, 3),
            Cell::num(p.delta, 3),
            Cell::num(p.std_error, 4),
            Cell::text_if(p.at_bound, "at bound"),
        ])
    });
    const HEADER: &[&str] = &[
        "Parameter",
        "Nominal",
        "Estimate",
        "Delta",
        "Std. error",
        "Bound",
    ];
    Table::new(HEADER, rows)
}

/// What `model: auto` tried: each candidate's cross-validated RMS; the choice is flagged.
pub fn candidates(a: &AutoDoc) -> Table {
    let rows = a.candidates.iter().map(|c| {
        Row::new(vec![
            Cell::Text(c.name.clone()),
            Cell::Count(c.unknowns as u64),
            Cell::Num(c.cv_rms_mm, 4),
            c.note.clone().map_or(Cell::Blank, Cell::Text),
        ])
        .flagged(c.name == a.chosen, Flag::Chosen)
    });
    const HEADER: &[&str] = &["Candidate", "Unknowns", "CV RMS mm", "Note"];
    Table::new(HEADER, rows).named("auto")
}

/// The rows the outlier screen suspects: file line, residual and whether its whole pose is.
pub fn outliers(d: &Stage2Doc) -> Table {
    let rows = d.outliers.iter().map(|o| {
        Row::new(vec![
            Cell::Count(o.line),
            Cell::num(o.residual_mm, 4),
            Cell::text_if(o.whole_pose, "every reading of its pose"),
        ])
    });
    const HEADER: &[&str] = &["Line", "Residual, mm", "Extent"];
    Table::new(HEADER, rows).named("outliers")
}

/// After `drop_outliers`: how each estimate moved from the first fit to the refit.
pub fn changes(first: &FirstFit) -> Table {
    let rows = first.changes.iter().map(|c| {
        Row::new(vec![
            Cell::param(&c.name, &c.unit),
            Cell::num(c.first_fit, 4),
            Cell::num(c.refit, 4),
            Cell::num(c.change, 4),
            Cell::Num(c.change_in_std_errors, 2),
        ])
    });
    const HEADER: &[&str] = &[
        "Parameter",
        "First fit",
        "Refit",
        "Change",
        "In std. errors",
    ];
    Table::new(HEADER, rows)
}

/// The calibrated DH table, one row a link (mm, degrees).
pub fn dh(CalibratedRobot(spec): &CalibratedRobot) -> Table {
    let rows = spec.joints.iter().enumerate().map(|(i, j)| {
        Row::new(vec![
            Cell::Count(i as u64 + 1),
            Cell::num(j.d, 3),
            Cell::num(j.a, 3),
            Cell::num(j.alpha, 3),
            Cell::num(j.theta, 3),
        ])
    });
    const HEADER: &[&str] = &["Link", "d mm", "a mm", "α deg", "θ offset deg"];
    Table::new(HEADER, rows)
}

/// Stage 1: each parameter over the starts; the variance test's suspects are flagged.
pub fn spreads(d: &Stage1Doc) -> Table {
    let rows = d.parameters.iter().map(|p| {
        Row::new(vec![
            Cell::param(&p.name, &p.unit),
            Cell::num(p.nominal, 3),
            Cell::num(p.mean, 3),
            Cell::num(p.variance, 3),
            Cell::num(p.min, 3),
            Cell::num(p.max, 3),
        ])
        .flagged(p.flagged, Flag::Flagged)
    });
    const HEADER: &[&str] = &["Parameter", "Nominal", "Mean", "Variance", "Min", "Max"];
    Table::new(HEADER, rows)
}

/// Which statistic of a validation a row gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatKind {
    /// `dX, dY, dZ` of the alignment (Table 4.1), 3D.
    AxisRms(usize),
    /// The position error's RMS after the alignment, 3D.
    Rms,
    Mean,
    Min,
    Max,
    Spread,
    StdDev,
    /// The radial residual's RMS, mean and largest magnitude, 1D.
    RadialRms,
    MeanAbs,
    MaxAbs,
    /// The largest group deviation of §4.2, 1D.
    Deviation,
}

/// A statistic of both models (mm) and the improvement percent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stat {
    pub kind: StatKind,
    pub nominal: Option<f64>,
    pub calibrated: Option<f64>,
    /// `None` for a statistic that has no improvement (min, spread, mean magnitude);
    /// `Some(None)` where the improvement is undefined (a nominal figure of 0).
    pub improvement: Option<Option<f64>>,
}

impl Stat {
    fn new(
        kind: StatKind,
        nominal: f64,
        calibrated: f64,
        improvement: Option<Option<f64>>,
    ) -> Stat {
        Stat {
            kind,
            nominal: Some(nominal),
            calibrated: Some(calibrated),
            improvement,
        }
    }
}

/// The error statistics of Table 4.3 (mean, min, max, spread, standard deviation).
fn error_stats(n: &ErrorStatsDoc, c: &ErrorStatsDoc, i: &ImprovementDoc) -> [Stat; 5] {
    [
        Stat::new(StatKind::Mean, n.mean, c.mean, Some(i.mean)),
        Stat::new(StatKind::Min, n.min, c.min, None),
        Stat::new(StatKind::Max, n.max, c.max, Some(i.max)),
        Stat::new(StatKind::Spread, n.spread, c.spread, None),
        Stat::new(StatKind::StdDev, n.std_dev, c.std_dev, Some(i.std_dev)),
    ]
}

/// The statistics of a validation: 3D the alignment's (Table 4.1) and the position error's,
/// 1D the radial residual's and the deviation.
pub fn validation(v: &ValidationDoc) -> Vec<Stat> {
    match v {
        ValidationDoc::ThreeD(v) => {
            let (n, c, i) = (&v.nominal, &v.calibrated, &v.improvement);
            let axis = (0..3).map(|k| {
                let p = i.axis_rms.and_then(|a| a[k]);
                Stat::new(StatKind::AxisRms(k), n.axis_rms[k], c.axis_rms[k], Some(p))
            });
            axis.chain([Stat::new(StatKind::Rms, n.rms, c.rms, Some(i.rms))])
                .chain(error_stats(&n.stats, &c.stats, i))
                .collect()
        }
        ValidationDoc::OneD(v) => {
            let (n, c, i) = (&v.nominal, &v.calibrated, &v.improvement);
            vec![
                Stat {
                    kind: StatKind::Deviation,
                    nominal: n.deviation,
                    calibrated: c.deviation,
                    improvement: Some(i.deviation),
                },
                Stat::new(StatKind::RadialRms, n.rms, c.rms, Some(i.rms)),
                Stat::new(StatKind::MeanAbs, n.mean_abs, c.mean_abs, None),
                Stat::new(StatKind::MaxAbs, n.max_abs, c.max_abs, Some(i.max_abs)),
            ]
        }
    }
}

/// The statistics of one validation test (Table 4.3's rows for "Step", "Cube", "Roll").
pub fn test_stats(t: &TestStatsDoc) -> [Stat; 5] {
    error_stats(&t.nominal, &t.calibrated, &t.improvement)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::docs::ResultDoc;

    fn fixture(name: &str) -> ResultDoc {
        let path = format!(
            "{}/tests/fixtures/results/{name}.json",
            env!("CARGO_MANIFEST_DIR")
        );
        ResultDoc::from_json(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    #[test]
    fn each_estimate_is_one_row_with_its_unit_precision_and_bound() {
        let doc = fixture("stage2_3d");
        let d = doc.stage2().unwrap();
        let t = estimates(d);
        assert_eq!(t.rows.len(), d.parameters.len());
        let (p, row) = (&d.parameters[0], &t.rows[0].cells);
        assert_eq!(row.len(), t.header.len());
        assert_eq!(row[0], Cell::param(&p.name, &p.unit));
        assert_eq!(row[4], Cell::Num(Some(p.std_error), 4));
        assert_eq!(row[5] == Cell::Blank, !p.at_bound);
    }

    #[test]
    fn a_3d_validation_gives_the_alignment_and_the_error_statistics() {
        let doc = fixture("stage2_3d");
        let v = doc.stage2().unwrap().validation.as_ref().unwrap();
        let stats = validation(v);
        let kinds: Vec<StatKind> = stats.iter().map(|s| s.kind).collect();
        assert_eq!(kinds[..3], [0, 1, 2].map(StatKind::AxisRms));
        assert_eq!(kinds[3], StatKind::Rms);
        assert_eq!(kinds.len(), 9);
        let min = stats.iter().find(|s| s.kind == StatKind::Min).unwrap();
        assert_eq!(min.improvement, None);
        assert_eq!(test_stats(&v.per_test()[0])[0].kind, StatKind::Mean);
    }
}
