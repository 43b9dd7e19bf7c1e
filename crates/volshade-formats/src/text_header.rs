//! The fields of a text header (NRRD's `field: value`, MetaImage's
//! `Key = Value` lines), as both formats look them up: the last value a
//! field is given wins.

use crate::error::FormatError;
use std::path::Path;

/// A header's fields in file order, keys as the format spells them.
pub(crate) struct TextFields(pub(crate) Vec<(String, String)>);

impl TextFields {
    /// The last value given for `key`.
    pub(crate) fn get(&self, key: &str) -> Option<&str> {
        self.0
            .iter()
            .rev()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// The number of axes `key` states: 2, 3 or 4 (the spatial axes, then
    /// time points).
    pub(crate) fn dimension(&self, path: &Path, key: &'static str) -> Result<usize, FormatError> {
        let n: usize = self
            .require(path, key)?
            .parse()
            .map_err(|_| FormatError::header(path, key, "is not a whole number"))?;
        if !(2..=4).contains(&n) {
            return Err(FormatError::unsupported(
                path,
                format!("{key} {n} (2, 3 or 4 are read)"),
            ));
        }
        Ok(n)
    }

    /// [`TextFields::get`], or the error that `key` is missing.
    pub(crate) fn require(&self, path: &Path, key: &'static str) -> Result<&str, FormatError> {
        self.get(key)
            .ok_or_else(|| FormatError::header(path, key, "is missing"))
    }
}
