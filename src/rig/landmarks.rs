//! The 68 iBUG / Multi-PIE facial landmarks: their left–right pairs and reading a
//! landmark table (CSV) that names the mesh vertex of each.

use std::path::Path;

use super::RigError;

/// Number of iBUG landmarks.
pub const LANDMARK_COUNT: usize = 68;

/// Left–right pairs of iBUG landmarks (index 0 is on the subject's right, −x).
/// Landmarks on the midline (8, 27–30, 33, 51, 57, 62, 66) are their own mirror.
pub const IBUG_MIRROR: [(usize, usize); 29] = [
    (0, 16),
    (1, 15),
    (2, 14),
    (3, 13),
    (4, 12),
    (5, 11),
    (6, 10),
    (7, 9),
    (17, 26),
    (18, 25),
    (19, 24),
    (20, 23),
    (21, 22),
    (31, 35),
    (32, 34),
    (36, 45),
    (37, 44),
    (38, 43),
    (39, 42),
    (40, 47),
    (41, 46),
    (48, 54),
    (49, 53),
    (50, 52),
    (55, 59),
    (56, 58),
    (60, 64),
    (61, 63),
    (65, 67),
];

/// Reads a landmark table: a CSV with a header, a `landmark` column numbering 0..67
/// and an integer column `vertex_column` with the mesh vertex of each (0-based).
///
/// # Errors
/// [`RigError::Landmarks`] when the file is missing, a column is absent, a value is not
/// an integer, or a landmark is missing or repeated.
pub fn read_landmarks_csv(
    path: &Path,
    vertex_column: &str,
) -> Result<[u32; LANDMARK_COUNT], RigError> {
    let err = |message: String| RigError::Landmarks {
        path: path.to_path_buf(),
        message,
    };
    let mut reader = csv::Reader::from_path(path).map_err(|e| err(e.to_string()))?;
    let headers = reader.headers().map_err(|e| err(e.to_string()))?.clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| {
                err(format!(
                    "no column '{name}' (columns: {})",
                    headers.iter().collect::<Vec<_>>().join(", ")
                ))
            })
    };
    let (lc, vc) = (col("landmark")?, col(vertex_column)?);
    let mut out = [u32::MAX; LANDMARK_COUNT];
    for (row, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| err(e.to_string()))?;
        let line = row + 2;
        let field = |c: usize, name: &str| {
            rec.get(c)
                .map(str::trim)
                .ok_or_else(|| err(format!("line {line}: no value in column '{name}'")))
        };
        let l: usize = field(lc, "landmark")?.parse().map_err(|_| {
            err(format!(
                "line {line}: landmark '{}' is not an integer",
                field(lc, "landmark").unwrap_or("")
            ))
        })?;
        let v: u32 = field(vc, vertex_column)?.parse().map_err(|_| {
            err(format!(
                "line {line}: {vertex_column} '{}' is not a vertex index",
                field(vc, vertex_column).unwrap_or("")
            ))
        })?;
        if l >= LANDMARK_COUNT {
            return Err(err(format!(
                "line {line}: landmark {l} is out of range 0..67"
            )));
        }
        if out[l] != u32::MAX {
            return Err(err(format!("line {line}: landmark {l} appears twice")));
        }
        out[l] = v;
    }
    if let Some(missing) = out.iter().position(|&v| v == u32::MAX) {
        return Err(err(format!(
            "landmark {missing} is missing (68 rows are needed)"
        )));
    }
    Ok(out)
}
