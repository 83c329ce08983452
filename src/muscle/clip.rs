//! An animation clip: keyframes read from a CSV whose first column is the time in
//! seconds and whose other columns are the rig's expressions (a weight) or its muscles
//! and tags (a contraction), each in 0..1. A fit carries the prototype's names over, so
//! a clip made for the prototype plays on every face fitted from it.
//!
//! ```text
//! time,happiness,jaw,zygomatic_major_left
//! 0.0,0,0,0
//! 0.5,0.8,0.2,0
//! 1.0,0,0,0.6
//! ```
//!
//! A key's pose is every column's contractions summed (an expression's scaled by its
//! weight); each sum must stay within 0..1, as [`super::deform`] asks of one.

use std::collections::BTreeMap;
use std::path::Path;

use crate::rig::Rig;

/// How far past 1 a key's summed contraction may lie by rounding alone (it is then 1).
const SUM_ROUNDING: f64 = 1e-9;

/// What a clip's column drives.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Channel {
    /// One of the rig's expressions, by weight.
    Expression(String),
    /// One of its muscles or tags, by contraction.
    Muscle(String),
}

impl Channel {
    pub fn name(&self) -> &str {
        match self {
            Channel::Expression(n) | Channel::Muscle(n) => n,
        }
    }
}

/// Keyframes: at `times[k]`, column `c` is at `values[k][c]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    pub times: Vec<f64>,
    pub channels: Vec<Channel>,
    pub values: Vec<Vec<f64>>,
}

/// Why a clip could not be read, with the line (1-based, the header is line 1) where
/// that says where.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ClipError {
    #[error("reading {path}: {message}")]
    Read { path: String, message: String },
    #[error("line {line}: {message}")]
    Csv { line: u64, message: String },
    #[error(
        "the first column is '{0}': it must be 'time' (seconds), then one column per expression, muscle or tag"
    )]
    NoTime(String),
    #[error(
        "the header names nothing to animate: after 'time', give columns named by the rig's expressions, muscles or tags"
    )]
    NoChannels,
    #[error("column '{0}' is neither an expression, a muscle nor a tag of the rig (it has: {1})")]
    Unknown(String, String),
    #[error("column '{0}' appears twice")]
    Repeated(String),
    #[error(
        "'{0}' is both an expression and a muscle or tag of the rig, so the column cannot say which"
    )]
    Ambiguous(String),
    #[error("the clip has no keyframes (only its header)")]
    Empty,
    #[error("line {line}: '{text}' in column '{column}' is not a number")]
    NotANumber {
        line: u64,
        column: String,
        text: String,
    },
    #[error("line {line}: '{column}' is {value}: weights and contractions lie in 0..1")]
    OutOfRange {
        line: u64,
        column: String,
        value: f64,
    },
    #[error(
        "line {line}: time {time} s must be a number, at least 0 and later than the line before's {previous} s"
    )]
    Time { line: u64, time: f64, previous: f64 },
    #[error(
        "line {line} (time {time} s): '{muscle}' adds up to {sum} over the columns that drive it ({from}); a contraction lies in 0..1"
    )]
    Sum {
        line: u64,
        time: f64,
        muscle: String,
        sum: f64,
        from: String,
    },
}

impl Clip {
    /// Reads a clip for `rig` from the CSV at `path`.
    ///
    /// # Errors
    /// [`ClipError`] for an unreadable file or any of [`Clip::parse`]'s.
    pub fn read(path: &Path, rig: &Rig) -> Result<Clip, ClipError> {
        let text = std::fs::read_to_string(path).map_err(|e| ClipError::Read {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Clip::parse(&text, rig)
    }

    /// Parses a clip for `rig` from CSV text.
    ///
    /// # Errors
    /// [`ClipError`]: a header that does not start with `time` or names something the
    /// rig lacks (or twice, or ambiguously), no keyframes, a value that is not a number
    /// or lies outside 0..1, times that are negative or do not increase, a key whose
    /// contractions add up to more than 1 for some muscle.
    pub fn parse(text: &str, rig: &Rig) -> Result<Clip, ClipError> {
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(text.as_bytes());
        let csv_error = |e: csv::Error| ClipError::Csv {
            line: e.position().map_or(0, |p| p.line()),
            message: e.to_string(),
        };
        let header = rdr.headers().map_err(csv_error)?.clone();
        let first = header.get(0).unwrap_or_default();
        if !first.eq_ignore_ascii_case("time") {
            return Err(ClipError::NoTime(first.to_string()));
        }
        let channels = header
            .iter()
            .skip(1)
            .map(|name| channel(rig, name))
            .collect::<Result<Vec<_>, _>>()?;
        if channels.is_empty() {
            return Err(ClipError::NoChannels);
        }
        for (i, c) in channels.iter().enumerate() {
            if channels[..i].iter().any(|d| d.name() == c.name()) {
                return Err(ClipError::Repeated(c.name().to_string()));
            }
        }
        let mut clip = Clip {
            times: Vec::new(),
            channels,
            values: Vec::new(),
        };
        for record in rdr.records() {
            let record = record.map_err(csv_error)?;
            let line = record.position().map_or(0, |p| p.line());
            let number = |i: usize| -> Result<f64, ClipError> {
                let text = record.get(i).unwrap_or_default();
                text.parse::<f64>().map_err(|_| ClipError::NotANumber {
                    line,
                    column: header.get(i).unwrap_or_default().to_string(),
                    text: text.to_string(),
                })
            };
            let time = number(0)?;
            let previous = clip.times.last().copied();
            if !time.is_finite() || time < 0.0 || previous.is_some_and(|p| time <= p) {
                return Err(ClipError::Time {
                    line,
                    time,
                    previous: previous.unwrap_or(0.0),
                });
            }
            let mut row = Vec::with_capacity(clip.channels.len());
            for (c, channel) in clip.channels.iter().enumerate() {
                let value = number(c + 1)?;
                if !(0.0..=1.0).contains(&value) {
                    return Err(ClipError::OutOfRange {
                        line,
                        column: channel.name().to_string(),
                        value,
                    });
                }
                row.push(value);
            }
            clip.times.push(time);
            clip.values.push(row);
            let key = clip.times.len() - 1;
            for (muscle, sum) in clip.contractions(rig, key) {
                if sum > 1.0 + SUM_ROUNDING {
                    return Err(ClipError::Sum {
                        line,
                        time,
                        from: clip.sources(rig, key, &muscle),
                        muscle,
                        sum,
                    });
                }
            }
        }
        if clip.times.is_empty() {
            return Err(ClipError::Empty);
        }
        Ok(clip)
    }

    /// Key `key`'s contractions, muscle or tag name → 0..1: every column's summed, an
    /// expression's scaled by its weight (sums past 1 by rounding clamped to 1).
    pub fn contractions(&self, rig: &Rig, key: usize) -> BTreeMap<String, f64> {
        self.contractions_of(rig, &self.values[key])
    }

    /// Every column's value at `time` seconds, linear between the keys around it (as a
    /// glTF viewer interpolates), held at the first and last key before and after.
    pub fn values_at(&self, time: f64) -> Vec<f64> {
        let after = self.times.partition_point(|&t| t <= time);
        if after == 0 {
            return self.values[0].clone();
        }
        if after == self.times.len() {
            return self.values[after - 1].clone();
        }
        let (t0, t1) = (self.times[after - 1], self.times[after]);
        let s = (time - t0) / (t1 - t0);
        (self.values[after - 1].iter().zip(&self.values[after]))
            .map(|(a, b)| a + s * (b - a))
            .collect()
    }

    /// The contractions of one row of column values (a key's, or [`Clip::values_at`]'s).
    /// Between two keys each sum lies between the keys' sums, so within 0..1.
    pub fn contractions_of(&self, rig: &Rig, row: &[f64]) -> BTreeMap<String, f64> {
        let mut out = BTreeMap::new();
        for (channel, &w) in self.channels.iter().zip(row) {
            for (muscle, c) in driven(rig, channel) {
                *out.entry(muscle).or_insert(0.0) += w * c;
            }
        }
        for v in out.values_mut() {
            if *v > 1.0 && *v <= 1.0 + SUM_ROUNDING {
                *v = 1.0;
            }
        }
        out
    }

    /// Which columns drive `muscle` at `key`, and by how much, for an error message.
    fn sources(&self, rig: &Rig, key: usize, muscle: &str) -> String {
        let parts: Vec<String> = (self.channels.iter().zip(&self.values[key]))
            .filter_map(|(channel, &w)| {
                let (_, c) = driven(rig, channel)
                    .into_iter()
                    .find(|(m, _)| m == muscle)?;
                (w * c != 0.0).then(|| format!("{} {:.3}", channel.name(), w * c))
            })
            .collect();
        parts.join(" + ")
    }

    /// The clip's length in seconds (its last key's time).
    pub fn duration(&self) -> f64 {
        self.times.last().copied().unwrap_or(0.0)
    }
}

/// The muscles and tags a column drives at full weight, with their contractions.
fn driven(rig: &Rig, channel: &Channel) -> Vec<(String, f64)> {
    match channel {
        Channel::Muscle(m) => vec![(m.clone(), 1.0)],
        Channel::Expression(e) => rig
            .expressions
            .iter()
            .find(|x| &x.name == e)
            .map(|x| {
                x.contractions
                    .iter()
                    .map(|(m, c)| (m.clone(), *c))
                    .collect()
            })
            .unwrap_or_default(),
    }
}

/// The channel a header names.
fn channel(rig: &Rig, name: &str) -> Result<Channel, ClipError> {
    let expression = rig.expressions.iter().any(|e| e.name == name);
    let muscle =
        rig.muscles.iter().any(|m| m.name() == name) || rig.tags.iter().any(|t| t.name == name);
    match (expression, muscle) {
        (true, true) => Err(ClipError::Ambiguous(name.to_string())),
        (true, false) => Ok(Channel::Expression(name.to_string())),
        (false, true) => Ok(Channel::Muscle(name.to_string())),
        (false, false) => {
            let names: Vec<&str> = (rig.expressions.iter().map(|e| e.name.as_str()))
                .chain(rig.muscles.iter().map(|m| m.name()))
                .chain(rig.tags.iter().map(|t| t.name.as_str()))
                .collect();
            let mut has = names.join(", ");
            if name.contains("blink") && rig.version < 2 {
                has += "; a rig of format version 1 has no blinks: `facemorph rig` makes it again";
            }
            Err(ClipError::Unknown(name.to_string(), has))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::prototype::builtin_prototype;

    #[test]
    fn a_key_sums_its_columns_contractions() {
        let p = builtin_prototype();
        let happy = &p.rig.expressions[0];
        let (muscle, c) = happy
            .contractions
            .iter()
            .find(|(_, c)| **c > 0.2 && **c < 0.9)
            .expect("a muscle partly contracted by the first expression");
        let text = format!(
            "time,{h},{muscle}\n0,0,0\n# a comment\n0.5, 0.5 ,0.1\n1.25,1,0\n",
            h = happy.name
        );
        let clip = Clip::parse(&text, &p.rig).unwrap();
        assert_eq!(clip.times, [0.0, 0.5, 1.25]);
        assert_eq!(clip.duration(), 1.25);
        assert_eq!(
            clip.channels,
            [
                Channel::Expression(happy.name.clone()),
                Channel::Muscle(muscle.clone())
            ]
        );
        assert!(clip.contractions(&p.rig, 0).values().all(|v| *v == 0.0));
        let mid = clip.contractions(&p.rig, 1);
        assert!((mid[muscle] - (0.5 * c + 0.1)).abs() < 1e-12);
        let full = clip.contractions(&p.rig, 2);
        for (m, c) in &happy.contractions {
            assert!((full[m] - c).abs() < 1e-12, "{m}");
        }
        // Between keys, linear; before the first and after the last, held.
        for (k, &t) in clip.times.iter().enumerate() {
            assert_eq!(clip.values_at(t), clip.values[k]);
        }
        assert_eq!(clip.values_at(0.25), [0.25, 0.05]);
        assert_eq!(clip.values_at(0.875), [0.75, 0.05]);
        assert_eq!(clip.values_at(-1.0), clip.values[0]);
        assert_eq!(clip.values_at(9.0), clip.values[2]);
    }

    #[test]
    fn the_example_clip_plays_on_a_rig_made_from_landmarks() {
        let p = builtin_prototype();
        let clip = Clip::parse(include_str!("../../examples/clips/hello.csv"), &p.rig).unwrap();
        assert_eq!((clip.times.len(), clip.duration()), (9, 3.0));
        // Its blink closes both eyes at 2 s.
        let at = clip.times.iter().position(|&t| t == 2.0).unwrap();
        let c = clip.contractions(&p.rig, at);
        assert_eq!((c["blink_left"], c["blink_right"]), (1.0, 1.0));
    }

    #[test]
    fn bad_clips_are_refused_with_where_and_why() {
        let p = builtin_prototype();
        let happy = p.rig.expressions[0].name.clone();
        let (muscle, c) = p.rig.expressions[0]
            .contractions
            .iter()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap();
        let err = |text: &str| Clip::parse(text, &p.rig).unwrap_err();
        assert_eq!(err("t,jaw\n0,0\n"), ClipError::NoTime("t".into()));
        assert_eq!(err("time\n0\n"), ClipError::NoChannels);
        assert!(
            matches!(err("time,smirk\n0,0\n"), ClipError::Unknown(n, has) if n == "smirk" && has.contains("jaw"))
        );
        // A rig of version 1 (before blinks) asked for a blink: told how to get one.
        let mut old = p.rig.clone();
        old.version = 1;
        old.tags.retain(|t| t.kind != crate::rig::TagKind::Blink);
        old.expressions.retain(|e| e.name != "blink");
        let e = Clip::parse("time,blink\n0,1\n", &old)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("version 1 has no blinks") && e.contains("facemorph rig"),
            "{e}"
        );
        let e = err("time,blinkk\n0,1\n").to_string();
        assert!(!e.contains("version 1"), "{e}");
        assert_eq!(
            err("time,jaw,jaw\n0,0,0\n"),
            ClipError::Repeated("jaw".into())
        );
        assert_eq!(err("time,jaw\n"), ClipError::Empty);
        assert!(
            matches!(err("time,jaw\n0,0\n1,abc\n"), ClipError::NotANumber { line: 3, text, .. } if text == "abc")
        );
        assert!(
            matches!(err("time,jaw\n0,1.5\n"), ClipError::OutOfRange { line: 2, value, .. } if value == 1.5)
        );
        assert!(matches!(
            err("time,jaw\n0,nan\n"),
            ClipError::OutOfRange { line: 2, .. }
        ));
        assert!(matches!(
            err("time,jaw\n1,0\n1,0\n"),
            ClipError::Time { line: 3, .. }
        ));
        assert!(matches!(
            err("time,jaw\n-1,0\n"),
            ClipError::Time { line: 2, .. }
        ));
        assert!(matches!(
            err("time,jaw\ninf,0\n"),
            ClipError::Time { line: 2, .. }
        ));
        assert!(matches!(
            err("time,jaw\n0,0,1\n"),
            ClipError::Csv { line: 2, .. }
        ));
        // The happiest muscle driven twice past 1: the message names both columns.
        let extra = 1.0 - c + 0.2;
        let e = err(&format!("time,{happy},{muscle}\n0,1,{extra}\n"));
        let ClipError::Sum {
            line,
            muscle: m,
            from,
            ..
        } = &e
        else {
            panic!("{e}")
        };
        assert_eq!((*line, m), (2, muscle));
        assert!(
            from.contains(&happy) && from.contains(muscle.as_str()),
            "{e}"
        );
    }
}
