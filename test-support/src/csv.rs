//! The CSV outputs of a run (`log.csv`, `plans.csv`: a header line, then comma-separated values
//! with no quoting), read by column name.

use std::fmt::Debug;
use std::path::Path;
use std::str::FromStr;

/// A CSV file read whole: its header and its rows.
pub struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    /// Reads `path`; panics, naming the file, if it cannot be read or has no header.
    pub fn read(path: &Path) -> Csv {
        let text =
            std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut lines = text.lines();
        let split = |l: &str| l.split(',').map(str::to_string).collect::<Vec<_>>();
        let header = split(
            lines
                .next()
                .unwrap_or_else(|| panic!("{}: no header", path.display())),
        );
        Csv {
            header,
            rows: lines.map(split).collect(),
        }
    }

    /// The rows after the header, in order.
    pub fn rows(&self) -> impl Iterator<Item = Row<'_>> {
        self.rows.iter().map(|fields| Row { csv: self, fields })
    }

    fn column(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }
}

/// One row of a [`Csv`].
pub struct Row<'a> {
    csv: &'a Csv,
    fields: &'a [String],
}

impl Row<'_> {
    /// The value in column `name`, parsed; panics if the column is missing or does not parse.
    pub fn get<T: FromStr>(&self, name: &str) -> T
    where
        T::Err: Debug,
    {
        let field = &self.fields[self.csv.column(name)];
        field
            .parse()
            .unwrap_or_else(|e| panic!("column {name}: {field:?}: {e:?}"))
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn columns_by_name() {
        let dir = crate::scratch("csv");
        let path = dir.join("t.csv");
        std::fs::write(&path, "t,status,nodes\n0.1,optimal,3\n0.2,fallback,0\n").unwrap();
        let csv = super::Csv::read(&path);
        let rows: Vec<(f64, String, u64)> = csv
            .rows()
            .map(|r| (r.get("t"), r.get("status"), r.get("nodes")))
            .collect();
        assert_eq!(
            rows,
            [(0.1, "optimal".into(), 3), (0.2, "fallback".into(), 0)]
        );
        let _ = std::fs::remove_dir_all(dir);
    }
}
