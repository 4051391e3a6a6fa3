//! What mill-host builds with cargo when it needs it, beside its own
//! executable: the firmware process `mill-firmware` and the FMU's library
//! `libmill_stand.so` (the board image has its own workspace:
//! `link::qemu::board_image`). Built on first use, and again when a source
//! of it is newer than the file, so that a changed tree never runs an old
//! build.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::SystemTime;

/// A binary or library of the workspace that mill-host runs or packs.
pub struct Artifact {
    /// File name beside mill-host.
    pub file: &'static str,
    /// What cargo builds it with: `-p PACKAGE` and the target's flags.
    pub cargo_args: &'static [&'static str],
    /// The workspace's crate folders it is built from.
    pub crates: &'static [&'static str],
    /// The environment variable that names another file instead.
    pub env: &'static str,
}

/// `mill-firmware` (the `ipc` crate's binary), built with `-p host` among
/// the packages: cargo unifies features over the packages it is given, so
/// `-p ipc` alone would build iceoryx2, serde and the workspace's crates a
/// second time with the smaller set of the `ipc` crate's graph (`host`'s
/// `shared/snapshot`, its `toml` and `clap` enable features `ipc` alone
/// does not), and a first `mill-host run` would compile them twice.
pub const FIRMWARE: Artifact = Artifact {
    file: "mill-firmware",
    cargo_args: &["-p", "host", "-p", "ipc", "--bin", "mill-firmware"],
    crates: &["shared", "firmware", "ipc"],
    env: "MILL_FIRMWARE",
};

/// The FMU's shared library (`host/fmu`).
pub const FMU_LIBRARY: Artifact = Artifact {
    file: "libmill_stand.so",
    cargo_args: &["-p", "mill-fmu", "--lib"],
    crates: &["shared", "firmware", "ipc", "host", "host/fmu"],
    env: "MILL_FMU_LIBRARY",
};

/// Newest modification time of the files under `dir` (recursively).
pub fn newest(dir: &Path) -> Option<SystemTime> {
    let mut best = None;
    for e in std::fs::read_dir(dir).ok()?.flatten() {
        let p = e.path();
        let t = if p.is_dir() { newest(&p) } else { e.metadata().and_then(|m| m.modified()).ok() };
        best = best.max(t);
    }
    best
}

/// Whether a file or folder of `sources` is newer than `built` (or `built`
/// is not there).
pub fn stale(built: &Path, sources: &[PathBuf]) -> bool {
    let Ok(at) = std::fs::metadata(built).and_then(|m| m.modified()) else { return true };
    sources.iter().any(|s| {
        let t = if s.is_dir() { newest(s) } else { std::fs::metadata(s).and_then(|m| m.modified()).ok() };
        t.is_some_and(|t| t > at)
    })
}

/// Why an artifact cannot be had: not there and no workspace to build it
/// in, or the build failed or was stopped.
#[derive(Debug, thiserror::Error)]
pub enum ArtifactError {
    /// The running executable's path is unknown.
    #[error("cannot locate mill-host: {0}")]
    NoExe(std::io::Error),
    /// Not beside mill-host (before a build, or after one).
    #[error("{file} {}not found beside {}; set {env}", if *built { "built but " } else { "" }, beside.display())]
    NotFound {
        /// The artifact's file name.
        file: &'static str,
        /// The executable it was looked for beside.
        beside: PathBuf,
        /// The environment variable that names it.
        env: &'static str,
        /// Whether a build ran first.
        built: bool,
    },
    /// cargo could not be started.
    #[error("{file} not found beside {} and cargo failed to start: {source}", beside.display())]
    NoCargo {
        /// The artifact's file name.
        file: &'static str,
        /// The executable it was looked for beside.
        beside: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The stop flag was set during the build.
    #[error("interrupted while building {0}")]
    Interrupted(&'static str),
    /// Waiting for cargo failed.
    #[error("waiting for cargo building {file}: {source}")]
    Wait {
        /// The artifact's file name.
        file: &'static str,
        /// Why.
        source: std::io::Error,
    },
    /// cargo failed (its output says why).
    #[error("building {0} failed (see the cargo output above)")]
    Failed(&'static str),
}

impl Artifact {
    /// The file: the environment's, or the one beside mill-host, built with
    /// cargo when missing or older than its sources (when the workspace it
    /// was built from is still there). `stop` set while cargo builds stops
    /// the build (the process's Ctrl-C, `crate::stop::INTERRUPTED`).
    pub fn locate(&self, stop: &AtomicBool) -> Result<PathBuf, ArtifactError> {
        if let Some(p) = std::env::var_os(self.env) {
            return Ok(PathBuf::from(p));
        }
        let exe = std::env::current_exe().map_err(ArtifactError::NoExe)?;
        let dir = exe.parent().map(Path::to_path_buf).unwrap_or_default();
        // Integration tests run from target/<profile>/deps.
        let candidates = [dir.join(self.file), dir.join("..").join(self.file)];
        let found = candidates.iter().find(|p| p.is_file()).cloned();
        let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut sources = vec![workspace.join("Cargo.lock")];
        for c in self.crates {
            sources.push(workspace.join(c).join("src"));
            sources.push(workspace.join(c).join("Cargo.toml"));
        }
        match &found {
            Some(p) if !workspace.join("Cargo.toml").is_file() || !stale(p, &sources) => return Ok(p.clone()),
            None if !workspace.join("Cargo.toml").is_file() => {
                return Err(ArtifactError::NotFound { file: self.file, beside: exe, env: self.env, built: false })
            }
            _ => {}
        }
        let release = !exe.to_string_lossy().contains("/debug/");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let why = if found.is_some() { "sources changed" } else { "first use" };
        ipc::errln!("mill-host: building {} ({why}) …", self.file);
        let mut cmd = Command::new(cargo);
        cmd.current_dir(&workspace).args(["build", "-q"]).args(self.cargo_args);
        if release {
            cmd.arg("--release");
        }
        let mut child =
            cmd.spawn().map_err(|e| ArtifactError::NoCargo { file: self.file, beside: exe.clone(), source: e })?;
        // Ctrl-C stops the build too (a run under way checks the flag only
        // once the build is done).
        let status = loop {
            match child.try_wait() {
                Ok(Some(status)) => break status,
                Ok(None) if stop.load(Ordering::Relaxed) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(ArtifactError::Interrupted(self.file));
                }
                Ok(None) => std::thread::sleep(std::time::Duration::from_millis(20)),
                Err(e) => return Err(ArtifactError::Wait { file: self.file, source: e }),
            }
        };
        if !status.success() {
            return Err(ArtifactError::Failed(self.file));
        }
        candidates.into_iter().find(|p| p.is_file()).ok_or(ArtifactError::NotFound {
            file: self.file,
            beside: exe,
            env: self.env,
            built: true,
        })
    }
}
