//! `harness package`: builds every FMU crate of the workspace in release mode and writes
//! `target/fmu/<modelIdentifier>.fmu`, then packs every shipped system
//! `harness/systems/<system>.ssd` with its FMUs into `target/ssp/<system>.ssp`.
//!
//! Where `cargo-zigbuild` is found (on `PATH`, or in the workspace's `.venv`, where
//! `tests/run.sh` installs it with `ziglang` from `tests/requirements.txt`), the libraries
//! are linked against glibc 2.17, the manylinux2014 baseline, so that they load on any
//! Linux of the last decade; without it, a plain `cargo build` links against this
//! machine's glibc, and packaging says so.
//!
//! An FMU crate is a workspace package with a `cdylib` target and
//! `[package.metadata.fmu] model-identifier = "..."`. Its `modelDescription.xml` and
//! `documentation/index.html` are read from the built library itself
//! (`kitefmu_model_description`, `kitefmu_documentation`), so the archive always carries
//! the description of the code it ships.

use cosim_master::error::{Error, Result};
use cosim_master::fmu::PLATFORM;
use std::ffi::{c_char, CStr};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Where and how to package.
#[derive(Debug, Clone)]
pub struct PackageOptions {
    /// The workspace root (the folder with the top `Cargo.toml`).
    pub workspace: PathBuf,
    /// The `cargo` to run.
    pub cargo: PathBuf,
    /// Also rewrite `modelDescription/<modelIdentifier>.xml` and
    /// `docs/fmu/<modelIdentifier>.html` (the documentation page) in the workspace.
    pub write_model_descriptions: bool,
    /// Print cargo's output.
    pub verbose: bool,
    /// Link against this machine's glibc even where `cargo-zigbuild` is found.
    pub native: bool,
    /// Files to ship in an FMU's `resources/` folder: (modelIdentifier, file).
    pub resources: Vec<(String, PathBuf)>,
}

/// cargo-zigbuild points bindgen (fmi-sys, in the FMI 3.0 builds) at zig's C headers
/// with `-nostdinc -c-isystem ...`, where libclang 14 finds no `stddef.h`. The bindings
/// are only the FMI headers' types, the same with the system's headers: a cargo
/// configuration clears the arguments (zigbuild sets them after the environment, a
/// forced `[env]` entry wins).
const BINDGEN_CONFIG: &str = r#"[env]
"BINDGEN_EXTRA_CLANG_ARGS_x86_64-unknown-linux-gnu" = { value = "", force = true }
BINDGEN_EXTRA_CLANG_ARGS_x86_64_unknown_linux_gnu = { value = "", force = true }
"#;

/// The glibc the portable libraries are linked against (the manylinux2014 baseline).
pub const GLIBC_BASELINE: &str = "2.17";

/// The shipped libraries leave out the debug information (the symbols stay, for
/// profilers): 1 MB instead of 7 MB each, which every master unzips at every load.
const STRIP: (&str, &str) = ("CARGO_PROFILE_RELEASE_STRIP", "debuginfo");

/// The Rust target of the portable build: `cargo zigbuild` reads the glibc version from
/// its suffix.
const PORTABLE_TARGET: &str = "x86_64-unknown-linux-gnu";

/// `cargo-zigbuild`: on `PATH`, else in the workspace's `.venv/bin`.
fn find_zigbuild(workspace: &Path) -> Option<PathBuf> {
    let on_path = std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|dir| dir.join("cargo-zigbuild"))
            .find(|p| p.is_file())
    });
    on_path.or_else(|| {
        let venv = workspace.join(".venv/bin/cargo-zigbuild");
        venv.is_file().then_some(venv)
    })
}

impl PackageOptions {
    /// The workspace this harness was built in, and the `cargo` that runs it (if any).
    pub fn for_this_workspace() -> Self {
        PackageOptions {
            workspace: default_workspace(),
            cargo: std::env::var_os("CARGO").map_or_else(|| PathBuf::from("cargo"), PathBuf::from),
            write_model_descriptions: false,
            verbose: false,
            native: false,
            resources: Vec::new(),
        }
    }
}

/// The workspace root this crate was compiled in.
pub fn default_workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

/// The FMI version an FMU crate exports (`[package.metadata.fmu] fmi-version`, "2.0" when
/// not given).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FmiVersion {
    /// `target/fmu/<modelIdentifier>.fmu`, the product.
    Fmi2,
    /// `target/fmu3/<modelIdentifier>.fmu`, built with fmi-export (`fmi3-cosim`).
    Fmi3,
}

impl FmiVersion {
    /// The folder under the target directory its FMUs go to.
    pub fn folder(self) -> &'static str {
        match self {
            FmiVersion::Fmi2 => "fmu",
            FmiVersion::Fmi3 => "fmu3",
        }
    }

    /// The platform folder of `binaries/` (FMI 2.0's names, FMI 3.0's platform tuples).
    pub fn platform(self) -> &'static str {
        match self {
            FmiVersion::Fmi2 => PLATFORM,
            FmiVersion::Fmi3 => cosim_master::fmu::PLATFORM_TUPLE,
        }
    }

    /// The symbols of a built library that return its model description and its
    /// documentation page.
    fn text_symbols(self) -> (&'static [u8], &'static [u8]) {
        match self {
            FmiVersion::Fmi2 => (b"kitefmu_model_description\0", b"kitefmu_documentation\0"),
            FmiVersion::Fmi3 => (
                b"kitefmu_fmi3_model_description\0",
                b"kitefmu_fmi3_documentation\0",
            ),
        }
    }
}

/// One FMU crate of the workspace.
#[derive(Debug, Clone, PartialEq)]
pub struct FmuCrate {
    pub package: String,
    pub lib_name: String,
    pub model_identifier: String,
    pub fmi_version: FmiVersion,
}

/// A packaged FMU.
#[derive(Debug, Clone, PartialEq)]
pub struct Packaged {
    pub model_identifier: String,
    pub path: PathBuf,
}

/// What `harness package` wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Packages {
    /// `target/fmu/<modelIdentifier>.fmu`, in workspace order.
    pub fmus: Vec<Packaged>,
    /// `target/fmu3/<modelIdentifier>.fmu` (the FMI 3.0 builds), in workspace order.
    pub fmus3: Vec<Packaged>,
    /// `target/ssp/<system>.ssp`, one per shipped system file, by name.
    pub systems: Vec<PathBuf>,
}

fn run(command: &mut Command, what: &str, verbose: bool) -> Result<Vec<u8>> {
    let output = command
        .output()
        .map_err(|e| Error::Package(format!("cannot run {what}: {e}")))?;
    if verbose || !output.status.success() {
        std::io::stderr().write_all(&output.stderr).ok();
    }
    if !output.status.success() {
        return Err(Error::Package(format!("{what} failed ({})", output.status)));
    }
    Ok(output.stdout)
}

/// The FMU crates and the target directory, from `cargo metadata`.
pub fn discover(options: &PackageOptions) -> Result<(Vec<FmuCrate>, PathBuf)> {
    let stdout = run(
        Command::new(&options.cargo)
            .args(["metadata", "--format-version", "1", "--no-deps"])
            .current_dir(&options.workspace),
        "cargo metadata",
        false,
    )?;
    let meta: serde_json::Value = serde_json::from_slice(&stdout)
        .map_err(|e| Error::Package(format!("cargo metadata printed no JSON: {e}")))?;
    let target = meta["target_directory"]
        .as_str()
        .map(PathBuf::from)
        .ok_or_else(|| Error::Package("cargo metadata has no target_directory".into()))?;
    let mut crates = Vec::new();
    for package in meta["packages"].as_array().into_iter().flatten() {
        let Some(model_identifier) = package["metadata"]["fmu"]["model-identifier"].as_str() else {
            continue;
        };
        let lib = package["targets"]
            .as_array()
            .into_iter()
            .flatten()
            .find(|t| {
                t["kind"]
                    .as_array()
                    .is_some_and(|k| k.iter().any(|k| k == "cdylib"))
            });
        let Some(lib_name) = lib.and_then(|t| t["name"].as_str()) else {
            return Err(Error::Package(format!(
                "{} declares an FMU but has no cdylib target",
                package["name"]
            )));
        };
        let fmi_version = match package["metadata"]["fmu"]["fmi-version"].as_str() {
            None | Some("2.0") => FmiVersion::Fmi2,
            Some("3.0") => FmiVersion::Fmi3,
            Some(other) => {
                return Err(Error::Package(format!(
                    "{} declares fmi-version \"{other}\" (\"2.0\" or \"3.0\")",
                    package["name"]
                )))
            }
        };
        crates.push(FmuCrate {
            package: package["name"].as_str().unwrap_or_default().to_string(),
            lib_name: lib_name.replace('-', "_"),
            model_identifier: model_identifier.to_string(),
            fmi_version,
        });
    }
    Ok((crates, target))
}

/// Builds and packages every FMU crate, then packs the shipped systems.
///
/// The FMI 2.0 and the FMI 3.0 crates build in two cargo runs, so that cargo's feature
/// unification does not put the FMI 2.0 symbols into the FMI 3.0 libraries (an FMI 3.0
/// crate links its FMI 2.0 crate's model without its `fmi2` feature).
pub fn package_workspace(options: &PackageOptions) -> Result<Packages> {
    let (crates, target) = discover(options)?;
    if crates.is_empty() {
        return Err(Error::Package("no FMU crates in the workspace".into()));
    }
    if let Some((id, _)) = options
        .resources
        .iter()
        .find(|(id, _)| !crates.iter().any(|c| &c.model_identifier == id))
    {
        let known: Vec<&str> = crates
            .iter()
            .filter(|c| c.fmi_version == FmiVersion::Fmi2)
            .map(|c| c.model_identifier.as_str())
            .collect();
        return Err(Error::Usage(format!(
            "--resource {id}=...: no FMU {id} in the workspace (there are {})",
            known.join(", ")
        )));
    }
    let zigbuild = (!options.native)
        .then(|| find_zigbuild(&options.workspace))
        .flatten();
    if zigbuild.is_none() && !options.native {
        eprintln!(
            "note: cargo-zigbuild not found (tests/run.sh installs it in .venv): the FMUs \
             need this machine's glibc, not {GLIBC_BASELINE}"
        );
    }
    let mut packaged = [Vec::new(), Vec::new()];
    for (version, out) in [FmiVersion::Fmi2, FmiVersion::Fmi3]
        .iter()
        .zip(&mut packaged)
    {
        let group: Vec<&FmuCrate> = crates
            .iter()
            .filter(|c| c.fmi_version == *version)
            .collect();
        if group.is_empty() {
            continue;
        }
        // The FMI 3.0 crates link the FMI 2.0 crates without their `fmi2` feature: in a
        // target directory of their own, so that neither build overwrites the other's
        // libraries of those crates (and neither rebuilds them every time).
        let build_dir = match version {
            FmiVersion::Fmi2 => target.clone(),
            FmiVersion::Fmi3 => target.join("fmi3-build"),
        };
        let release = build(options, zigbuild.as_deref(), &build_dir, &group)?;
        *out = package_group(options, &target, &release, &group)?;
    }
    let [fmus, fmus3] = packaged;
    let systems = pack_systems(
        &options.workspace.join("harness").join("systems"),
        &target.join("ssp"),
    )?;
    Ok(Packages {
        fmus,
        fmus3,
        systems,
    })
}

/// Builds the libraries of `group` in release mode in the target directory `target`; the
/// folder they are in.
fn build(
    options: &PackageOptions,
    zigbuild: Option<&Path>,
    target: &Path,
    group: &[&FmuCrate],
) -> Result<PathBuf> {
    match zigbuild {
        Some(zigbuild) => {
            let mut build = Command::new(zigbuild);
            // cargo-zigbuild finds zig as `python3 -m ziglang` next to itself.
            let bin = zigbuild.parent().unwrap_or(Path::new("."));
            let path = std::env::var_os("PATH").unwrap_or_default();
            let paths = std::iter::once(bin.to_path_buf()).chain(std::env::split_paths(&path));
            let config = target.join("kitefmu-zigbuild-bindgen.toml");
            std::fs::create_dir_all(target).map_err(|e| Error::io(target, e))?;
            std::fs::write(&config, BINDGEN_CONFIG).map_err(|e| Error::io(&config, e))?;
            build
                .args(["zigbuild", "--release", "--quiet", "--config"])
                .arg(&config)
                .arg("--target-dir")
                .arg(target)
                .arg("--target")
                .arg(format!("{PORTABLE_TARGET}.{GLIBC_BASELINE}"))
                .env("CARGO", &options.cargo)
                .env(STRIP.0, STRIP.1)
                .env(
                    "PATH",
                    std::env::join_paths(paths).map_err(|e| Error::Package(e.to_string()))?,
                )
                .current_dir(&options.workspace);
            for c in group {
                build.args(["-p", &c.package]);
            }
            run(&mut build, "cargo zigbuild --release", options.verbose)?;
            Ok(target.join(PORTABLE_TARGET).join("release"))
        }
        None => {
            let mut build = Command::new(&options.cargo);
            build
                .args(["build", "--release", "--quiet", "--target-dir"])
                .arg(target)
                .env(STRIP.0, STRIP.1)
                .current_dir(&options.workspace);
            for c in group {
                build.args(["-p", &c.package]);
            }
            run(&mut build, "cargo build --release", options.verbose)?;
            Ok(target.join("release"))
        }
    }
}

/// Writes the FMUs of one FMI version from the libraries in `release`.
fn package_group(
    options: &PackageOptions,
    target: &Path,
    release: &Path,
    group: &[&FmuCrate],
) -> Result<Vec<Packaged>> {
    let mut packaged = Vec::new();
    for c in group {
        let version = c.fmi_version;
        let out_dir = target.join(version.folder());
        std::fs::create_dir_all(&out_dir).map_err(|e| Error::io(&out_dir, e))?;
        let library = release.join(format!(
            "{}{}{}",
            std::env::consts::DLL_PREFIX,
            c.lib_name,
            std::env::consts::DLL_SUFFIX
        ));
        let (description, documentation) = read_texts_of(&library, version)?;
        check_identifier(&description, &c.model_identifier, &library, version)?;
        if options.write_model_descriptions && version == FmiVersion::Fmi2 {
            let path = options
                .workspace
                .join("modelDescription")
                .join(format!("{}.xml", c.model_identifier));
            std::fs::write(&path, &description).map_err(|e| Error::io(&path, e))?;
            let docs = options.workspace.join("docs").join("fmu");
            std::fs::create_dir_all(&docs).map_err(|e| Error::io(&docs, e))?;
            let page = docs.join(format!("{}.html", c.model_identifier));
            std::fs::write(&page, &documentation).map_err(|e| Error::io(&page, e))?;
        }
        let path = out_dir.join(format!("{}.fmu", c.model_identifier));
        write_fmu(
            &path,
            &c.model_identifier,
            &description,
            &documentation,
            &library,
            version.platform(),
        )?;
        let files: Vec<PathBuf> = options
            .resources
            .iter()
            .filter(|(id, _)| *id == c.model_identifier)
            .map(|(_, file)| file.clone())
            .collect();
        if !files.is_empty() {
            with_resources(&path, &path, &files)?;
        }
        packaged.push(Packaged {
            model_identifier: c.model_identifier.clone(),
            path,
        });
    }
    Ok(packaged)
}

/// Packs every `<system>.ssd` in `systems` into `<out_dir>/<system>.ssp`.
pub fn pack_systems(systems: &Path, out_dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(systems).map_err(|e| Error::io(systems, e))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "ssd"))
        .collect();
    files.sort();
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let mut written = Vec::new();
    for ssd in files {
        let stem = ssd.file_stem().unwrap_or_default();
        let out = out_dir.join(stem).with_extension("ssp");
        cosim_master::ssp::pack(&ssd, &out)?;
        written.push(out);
    }
    Ok(written)
}

/// The model description and documentation a built FMI 2.0 FMU library carries.
pub fn read_texts(library: &Path) -> Result<(String, String)> {
    read_texts_of(library, FmiVersion::Fmi2)
}

/// The model description and documentation a built FMU library of `version` carries.
pub fn read_texts_of(library: &Path, version: FmiVersion) -> Result<(String, String)> {
    let fail = |message: String| Error::Fmu {
        path: library.to_path_buf(),
        message,
    };
    // SAFETY: the library is one this workspace just built; the two symbols return
    // NUL-terminated strings that live as long as the library.
    unsafe {
        let lib =
            libloading::Library::new(library).map_err(|e| fail(format!("cannot load: {e}")))?;
        let text = |name: &[u8]| -> Result<String> {
            let f = lib
                .get::<unsafe extern "C" fn() -> *const c_char>(name)
                .map_err(|e| fail(format!("no {}: {e}", String::from_utf8_lossy(name))))?;
            Ok(CStr::from_ptr(f()).to_string_lossy().into_owned())
        };
        let (description, documentation) = version.text_symbols();
        Ok((text(description)?, text(documentation)?))
    }
}

fn check_identifier(
    description: &str,
    expected: &str,
    library: &Path,
    version: FmiVersion,
) -> Result<()> {
    let found = match version {
        FmiVersion::Fmi2 => {
            cosim_master::model_description::ModelDescription::parse(description, library)?
                .co_simulation
                .map(|cs| cs.model_identifier)
                .unwrap_or_default()
        }
        FmiVersion::Fmi3 => {
            cosim_master::model_description::fmi3_model_identifier(description, library)?
        }
    };
    if found != expected {
        return Err(Error::Package(format!(
            "{} describes modelIdentifier \"{found}\" but Cargo.toml says \"{expected}\"",
            library.display()
        )));
    }
    Ok(())
}

/// The largest file [`with_resources`] ships (it is read into memory).
pub const MAX_RESOURCE_BYTES: u64 = 256 << 20;

/// Writes `fmu` to `out` with `files` added to its `resources/` folder under their file
/// names (an entry of the same name is replaced): a model finds them through
/// `fmuResourceLocation` (the controller's `path_file` is looked up there first). `out`
/// may be `fmu`; it is replaced whole, never left half written.
pub fn with_resources(fmu: &Path, out: &Path, files: &[PathBuf]) -> Result<()> {
    let mut added: Vec<(String, Vec<u8>)> = Vec::new();
    for file in files {
        let name = file
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| Error::Usage(format!("{}: no file name", file.display())))?;
        let metadata = std::fs::metadata(file).map_err(|e| Error::io(file, e))?;
        if !metadata.is_file() || metadata.len() > MAX_RESOURCE_BYTES {
            return Err(Error::Usage(format!(
                "{}: a resource must be a regular file of at most {MAX_RESOURCE_BYTES} bytes",
                file.display()
            )));
        }
        if added.iter().any(|(n, _)| n == name) {
            return Err(Error::Usage(format!("two resources named {name}")));
        }
        let bytes = std::fs::read(file).map_err(|e| Error::io(file, e))?;
        added.push((name.to_string(), bytes));
    }
    let source = std::fs::File::open(fmu).map_err(|e| Error::io(fmu, e))?;
    let bad = |e: zip::result::ZipError| Error::Package(format!("{}: {e}", fmu.display()));
    let mut archive = zip::ZipArchive::new(source).map_err(bad)?;
    cosim_master::archive::write_whole(out, |zip, partial| {
        for index in 0..archive.len() {
            let entry = archive.by_index_raw(index).map_err(bad)?;
            let replaced = entry
                .name()
                .strip_prefix("resources/")
                .is_some_and(|name| added.iter().any(|(n, _)| n == name));
            if !replaced {
                zip.raw_copy_file(entry)
                    .map_err(cosim_master::archive::zip_error(partial))?;
            }
        }
        let options = cosim_master::archive::options().unix_permissions(0o644);
        for (name, bytes) in &added {
            zip.start_file(format!("resources/{name}"), options)
                .map_err(cosim_master::archive::zip_error(partial))?;
            zip.write_all(bytes).map_err(|e| Error::io(partial, e))?;
        }
        Ok(())
    })
}

/// Writes the FMU archive whole or not at all ([`cosim_master::archive::write_whole`]).
fn write_fmu(
    path: &Path,
    id: &str,
    description: &str,
    documentation: &str,
    library: &Path,
    platform: &str,
) -> Result<()> {
    let binary = std::fs::read(library).map_err(|e| Error::io(library, e))?;
    let deflated = cosim_master::archive::options();
    // The library stored as it is: every master unpacks it for each process it loads the
    // FMU in, and inflating it took a quarter of a short run's whole time; stored, the FMU
    // is about twice the size (under 1 MB).
    let stored = deflated.compression_method(zip::CompressionMethod::Stored);
    let entries: [(String, &[u8], u32, _); 3] = [
        (
            "modelDescription.xml".into(),
            description.as_bytes(),
            0o644,
            deflated,
        ),
        (
            format!(
                "binaries/{platform}/{}",
                cosim_master::fmu::library_file(id)
            ),
            &binary,
            0o755,
            stored,
        ),
        (
            "documentation/index.html".into(),
            documentation.as_bytes(),
            0o644,
            deflated,
        ),
    ];
    cosim_master::archive::write_whole(path, |zip, partial| {
        for (name, bytes, mode, options) in entries {
            zip.start_file(name, options.unix_permissions(mode))
                .map_err(cosim_master::archive::zip_error(partial))?;
            zip.write_all(bytes).map_err(|e| Error::io(partial, e))?;
        }
        Ok(())
    })
}
