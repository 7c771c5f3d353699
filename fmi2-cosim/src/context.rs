//! What a model may know of its surroundings: the start time, the FMU's resources, its
//! instance name, and the master's logger.

use crate::ffi::Status;
use crate::instance::Logger;
use std::path::{Path, PathBuf};

/// Given to every call of a [`Model`](crate::Model), borrowed from the instance for the
/// call.
#[derive(Clone, Copy, Default)]
pub struct Context<'a> {
    /// The start time of `fmi2SetupExperiment`.
    pub start_time: f64,
    /// The FMU's unpacked `resources` folder, from `fmuResourceLocation`, where the master
    /// gave a `file:` URI of a folder that exists.
    pub resources: Option<&'a Path>,
    /// The instance name the master gave `fmi2Instantiate`.
    pub instance_name: &'a str,
    /// The master's logger, with the categories it enabled (none in a model's own tests).
    pub(crate) logger: Option<Logger<'a>>,
}

impl std::fmt::Debug for Context<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Context")
            .field("start_time", &self.start_time)
            .field("resources", &self.resources)
            .field("instance_name", &self.instance_name)
            .finish()
    }
}

impl<'a> Context<'a> {
    /// A context at `start_time` without resources or logger (for a model's own tests).
    pub fn at(start_time: f64) -> Self {
        Context {
            start_time,
            ..Context::default()
        }
    }

    /// A context at `start_time` with the resources folder `resources` and no logger.
    pub fn with_resources(start_time: f64, resources: Option<&'a Path>) -> Self {
        Context {
            start_time,
            resources,
            ..Context::default()
        }
    }

    /// Logs `message` through the master's logger, if the master enabled the category of
    /// `status` (`logEvents` for [`Status::Ok`]; warnings and errors unless switched off).
    pub fn log(&self, status: Status, message: &str) {
        if let Some(logger) = &self.logger {
            logger.log(status, message);
        }
    }

    /// Where a file a parameter names is read from: a relative path in the FMU's
    /// `resources` folder where it is there (a file shipped inside the `.fmu`), else
    /// against the working directory; an absolute path as it is.
    pub fn resolve(&self, file: &str) -> PathBuf {
        let path = Path::new(file);
        if path.is_relative() {
            if let Some(inside) = self.resources.map(|r| r.join(path)) {
                // A file (through a symlink too); a folder of that name is not one.
                if inside.is_file() {
                    return inside;
                }
            }
        }
        path.to_path_buf()
    }
}

impl Context<'_> {
    /// The text of a file a parameter names, found as [`Context::resolve`] says: only a
    /// regular file (a FIFO would block the open, `/dev/zero` never end), of at most
    /// `limit` bytes, read no further than that. The error says what was wrong and, for a
    /// relative name, where it was looked for.
    pub fn read_text(&self, file: &str, limit: u64) -> Result<String, String> {
        use std::io::Read;
        let found = self.resolve(file);
        let looked = match (&self.resources, Path::new(file).is_relative()) {
            (Some(resources), true) if found.as_os_str() == file => format!(
                " (looked in the FMU's resources {} and the working directory)",
                resources.display()
            ),
            _ if found.as_os_str() != file => format!(" ({})", found.display()),
            _ => String::new(),
        };
        let fail = |why: String| format!("{why}{looked}");
        let metadata = std::fs::metadata(&found).map_err(|e| fail(e.to_string()))?;
        if !metadata.is_file() {
            return Err(fail("not a regular file".into()));
        }
        if metadata.len() > limit {
            return Err(fail(format!(
                "{} bytes, more than the {limit} it may have",
                metadata.len()
            )));
        }
        let mut text = String::new();
        std::fs::File::open(&found)
            .map_err(|e| fail(e.to_string()))?
            .take(limit + 1)
            .read_to_string(&mut text)
            .map_err(|e| fail(e.to_string()))?;
        if text.len() as u64 > limit {
            return Err(fail(format!("more than the {limit} bytes it may have")));
        }
        Ok(text)
    }
}

/// The folder of a `file:` URI (`file:///a/b`, `file://localhost/a/b`, `file:/a/b`, any
/// case of `file`, with `%XX` escapes), if it names an existing folder by an absolute
/// path; `None` for other schemes, other hosts and broken escapes. Bytes, not text: a
/// Unix path need not be UTF-8.
pub fn resources_folder(uri: &[u8]) -> Option<PathBuf> {
    let (scheme, rest) = (uri.get(..5)?, &uri[5..]);
    if !scheme.eq_ignore_ascii_case(b"file:") {
        return None;
    }
    let path = match rest.strip_prefix(b"//") {
        Some(authority_and_path) => {
            let slash = authority_and_path.iter().position(|&b| b == b'/')?;
            let (host, path) = authority_and_path.split_at(slash);
            if !(host.is_empty() || host.eq_ignore_ascii_case(b"localhost")) {
                return None;
            }
            path
        }
        None => rest,
    };
    let path = path_of(percent_decoded(path)?)?;
    (path.is_absolute() && path.is_dir()).then_some(path)
}

/// A path from the decoded bytes of a URI's path: as they are on Unix; on Windows UTF-8,
/// `/C:/x` read as `C:/x`.
fn path_of(bytes: Vec<u8>) -> Option<PathBuf> {
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStringExt;
        Some(PathBuf::from(std::ffi::OsString::from_vec(bytes)))
    }
    #[cfg(not(unix))]
    {
        let text = String::from_utf8(bytes).ok()?;
        let drive = text.len() >= 3 && text.as_bytes()[2] == b':' && text.starts_with('/');
        Some(PathBuf::from(if drive { &text[1..] } else { &text[..] }))
    }
}

/// `%XX` escapes decoded (two hexadecimal digits each); `None` for a broken escape.
fn percent_decoded(bytes: &[u8]) -> Option<Vec<u8>> {
    let digit = |b: u8| char::from(b).to_digit(16);
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let (high, low) = (digit(*bytes.get(i + 1)?)?, digit(*bytes.get(i + 2)?)?);
            out.push((high * 16 + low) as u8);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    Some(out)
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
            format!("FILE://{escaped}"),
        ] {
            let found = resources_folder(uri.as_bytes());
            assert_eq!(found.as_deref(), Some(folder.as_path()), "{uri}");
        }
        for uri in [
            "http://example.com/resources".to_string(),
            format!("file://elsewhere{escaped}"),
            format!("file://{escaped}%2"),
            format!("file://{escaped}%+2"),
            format!("file://{escaped}/missing"),
            "file:.".to_string(),
            "file:".to_string(),
            String::new(),
        ] {
            assert_eq!(resources_folder(uri.as_bytes()), None, "{uri}");
        }
    }

    #[test]
    fn relative_files_are_found_in_the_resources_first() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("path.csv"), "x").unwrap();
        std::fs::create_dir(dir.path().join("folder.csv")).unwrap();
        let context = Context::with_resources(0.0, Some(dir.path()));
        let resolve = |file: &str| context.resolve(file);
        assert_eq!(resolve("path.csv"), dir.path().join("path.csv"));
        assert_eq!(resolve("other.csv"), PathBuf::from("other.csv"));
        // A folder of the name is no file: the working directory's is read (or refused).
        assert_eq!(resolve("folder.csv"), PathBuf::from("folder.csv"));
        assert_eq!(resolve("/abs/path.csv"), PathBuf::from("/abs/path.csv"));
        let without = Context::at(0.0);
        assert_eq!(without.resolve("path.csv"), PathBuf::from("path.csv"));
    }
}

#[cfg(all(test, unix))]
mod unix_tests {
    #[test]
    fn a_folder_whose_name_is_no_utf8_is_found() {
        use std::os::unix::ffi::OsStrExt;
        let dir = tempfile::tempdir().unwrap();
        let folder = dir.path().join(std::ffi::OsStr::from_bytes(b"res\xff"));
        std::fs::create_dir(&folder).unwrap();
        let uri = format!("file://{}/res%FF", dir.path().display());
        assert_eq!(super::resources_folder(uri.as_bytes()), Some(folder));
    }
}
