//! What a model may know of its surroundings: the start time and the FMU's resources.

use std::path::{Path, PathBuf};

/// Given to [`Model::initialize`](crate::Model::initialize).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Context {
    /// The start time of `fmi2SetupExperiment`.
    pub start_time: f64,
    /// The FMU's unpacked `resources` folder, from `fmuResourceLocation`, where the master
    /// gave a `file:` URI of a folder that exists.
    pub resources: Option<PathBuf>,
}

impl Context {
    /// A context at `start_time` without resources (for a model's own tests).
    pub fn at(start_time: f64) -> Self {
        Context {
            start_time,
            resources: None,
        }
    }

    /// Where a file a parameter names is read from: a relative path in the FMU's
    /// `resources` folder where it is there (a file shipped inside the `.fmu`), else
    /// against the working directory; an absolute path as it is.
    pub fn resolve(&self, file: &str) -> PathBuf {
        let path = Path::new(file);
        if path.is_relative() {
            if let Some(inside) = self.resources.as_ref().map(|r| r.join(path)) {
                if inside.exists() {
                    return inside;
                }
            }
        }
        path.to_path_buf()
    }
}

/// The folder of a `file:` URI (`file:///a/b`, `file://localhost/a/b`, `file:/a/b`, with
/// `%XX` escapes), if it names an existing folder; `None` for other schemes and NULL.
pub fn resources_folder(uri: &str) -> Option<PathBuf> {
    let rest = uri.strip_prefix("file:")?;
    let path = if let Some(authority_and_path) = rest.strip_prefix("//") {
        let slash = authority_and_path.find('/')?;
        let (host, path) = authority_and_path.split_at(slash);
        if !(host.is_empty() || host.eq_ignore_ascii_case("localhost")) {
            return None;
        }
        path
    } else {
        rest
    };
    let path = PathBuf::from(percent_decoded(path)?);
    path.is_dir().then_some(path)
}

/// `%XX` escapes decoded; `None` for a broken escape or bytes that are no UTF-8.
fn percent_decoded(text: &str) -> Option<String> {
    let bytes = text.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_uris_of_every_usual_form_name_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        let folder = dir.path().join("my resources");
        std::fs::create_dir(&folder).unwrap();
        let plain = folder.to_str().unwrap();
        let escaped = plain.replace(' ', "%20");
        for uri in [
            format!("file://{escaped}"),
            format!("file://localhost{escaped}"),
            format!("file:{escaped}"),
            format!("file://{plain}"),
        ] {
            assert_eq!(
                resources_folder(&uri).as_deref(),
                Some(folder.as_path()),
                "{uri}"
            );
        }
        for uri in [
            "http://example.com/resources".to_string(),
            format!("file://elsewhere{escaped}"),
            format!("file://{escaped}%2"),
            format!("file://{escaped}/missing"),
            String::new(),
        ] {
            assert_eq!(resources_folder(&uri), None, "{uri}");
        }
    }

    #[test]
    fn relative_files_are_found_in_the_resources_first() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("path.csv"), "x").unwrap();
        let context = Context {
            start_time: 0.0,
            resources: Some(dir.path().to_path_buf()),
        };
        assert_eq!(context.resolve("path.csv"), dir.path().join("path.csv"));
        assert_eq!(context.resolve("other.csv"), PathBuf::from("other.csv"));
        assert_eq!(
            context.resolve("/abs/path.csv"),
            PathBuf::from("/abs/path.csv")
        );
        assert_eq!(
            Context::at(0.0).resolve("path.csv"),
            PathBuf::from("path.csv")
        );
    }
}
