//! `mill-host fmu`: the plant as an FMI 2.0 (default) or, with `--fmi 3`,
//! FMI 3.0 co-simulation FMU for Linux x86_64 (`docs/fmu.md`). The shared library `mill_stand.so` (crate
//! `mill-fmu`, `host/fmu/`) is built on first use, as `mill-firmware` is;
//! the archive holds it, the model description from the key table
//! (`host::fmu`), and the scenario baked in as resources. Written under a
//! temporary name and renamed when complete.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::Serialize;

use super::common::{check_out, print_json, Common};
use super::CliError;
use crate::fmu::{self, Role, MODEL_IDENTIFIER};
use crate::output::AtomicFile;
use crate::sim::RunError;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The FMU to write.
    #[arg(long, value_name = "FILE", default_value = "mill-stand.fmu")]
    out: PathBuf,
    /// The FMI version: 2 (FMI 2.0, what most importers handle best) or 3
    /// (FMI 3.0); the same library and plant either way.
    #[arg(long, value_name = "VERSION", default_value = "2")]
    fmi: String,
    #[command(flatten)]
    common: Common,
}

#[derive(Serialize)]
struct Summary {
    fmu: String,
    fmi_version: &'static str,
    kind: &'static str,
    model_identifier: &'static str,
    guid: String,
    step_s: f64,
    inputs: Vec<&'static str>,
    outputs: Vec<&'static str>,
    parameters: usize,
    bytes: u64,
}

pub fn main(a: Args) -> Result<(), CliError> {
    let three = match a.fmi.trim() {
        "2" | "2.0" => false,
        "3" | "3.0" => true,
        other => {
            return Err(crate::scenario::InputError(format!("--fmi {other}: the FMI version must be 2 or 3")).into())
        }
    };
    let sc = a.common.load()?;
    // Before the library's build (minutes the first time): a folder, a
    // missing folder, no permission are refused now.
    check_out(Some(&a.out))?;
    // The description needs a buildable plant only at instantiation, but a
    // scenario that cannot be built is better refused now.
    crate::sim::build_plant(&sc.plant)?;
    let scenario_text = match &a.common.scenario {
        Some(p) => crate::text::read_bounded(p)?,
        None => String::new(),
    };
    let sets: String = a.common.sets.iter().map(|s| format!("{s}\n")).collect();
    let library = library().map_err(|e| RunError::Io(e.to_string()))?;
    let so = stripped(&library).map_err(|e| RunError::Io(format!("cannot read {}: {e}", library.display())))?;
    let mut identity = Vec::new();
    let version: &[u8] = if three { b"3.0" } else { b"2.0" };
    let mut parts = vec![env!("CARGO_PKG_VERSION").as_bytes(), scenario_text.as_bytes(), sets.as_bytes(), &so];
    // The 2.0 identity is as it was; the 3.0 one differs by the version.
    if three {
        parts.push(version);
    }
    for part in parts {
        identity.extend((part.len() as u64).to_le_bytes());
        identity.extend(part);
    }
    let guid = fmu::guid(&identity);
    let (xml, platform) = if three {
        (fmu::model_description_3(&sc, &guid)?, "x86_64-linux")
    } else {
        (fmu::model_description(&sc, &guid)?, "linux64")
    };
    let io = |e: std::io::Error| RunError::Io(format!("cannot write {}: {}", a.out.display(), e));
    let mut file = AtomicFile::create(&a.out).map_err(io)?;
    {
        let mut zip = zip::ZipWriter::new(file.out());
        let deflate = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
        let zerr = |e: zip::result::ZipError| RunError::Io(format!("cannot write {}: {e}", a.out.display()));
        let entries: [(String, &[u8]); 5] = [
            ("modelDescription.xml".into(), xml.as_bytes()),
            (format!("binaries/{platform}/{MODEL_IDENTIFIER}.so"), &so),
            ("resources/scenario.toml".into(), scenario_text.as_bytes()),
            ("resources/sets.txt".into(), sets.as_bytes()),
            ("resources/guid.txt".into(), guid.as_bytes()),
        ];
        for (name, bytes) in entries {
            zip.start_file(name, deflate).map_err(zerr)?;
            zip.write_all(bytes).map_err(io)?;
        }
        zip.finish().map_err(zerr)?;
    }
    let path = file.commit().map_err(io)?;
    let vars = fmu::variables();
    let names = |f: fn(&Role) -> bool| vars.iter().filter(|v| f(&v.role)).map(|v| v.name).collect::<Vec<_>>();
    print_json(&Summary {
        fmu: path.display().to_string(),
        fmi_version: if three { "3.0" } else { "2.0" },
        kind: "co-simulation",
        model_identifier: MODEL_IDENTIFIER,
        guid,
        step_s: 1.0 / sc.plant.control_rate_hz,
        inputs: names(|r| matches!(r, Role::Input(_))),
        outputs: names(|r| matches!(r, Role::Output(_))),
        parameters: names(|r| matches!(r, Role::Parameter(_))).len(),
        bytes: std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0),
    })?;
    Ok(())
}

/// The library's bytes without debug information (the release profile keeps
/// it for flame graphs; an FMU does not need 30 MB of it), when `strip` is
/// there; otherwise as built.
fn stripped(library: &Path) -> std::io::Result<Vec<u8>> {
    // Removed on drop, and on Ctrl-C (`output::remove_temporaries`).
    let tmp = crate::output::Temporary::new(std::env::temp_dir().join(format!("mill-stand-{}.so", std::process::id())));
    let ok = Command::new("strip")
        .arg("--strip-debug")
        .arg("-o")
        .arg(tmp.path())
        .arg(library)
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if ok {
        std::fs::read(tmp.path())
    } else {
        std::fs::read(library)
    }
}

/// `libmill_stand.so`: beside mill-host, built with cargo on first use or
/// when its sources changed ([`crate::artifact`]; `MILL_FMU_LIBRARY` names
/// another).
pub fn library() -> Result<PathBuf, crate::artifact::ArtifactError> {
    crate::artifact::FMU_LIBRARY.locate(&crate::stop::INTERRUPTED)
}
