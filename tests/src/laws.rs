//! Laws as data for the tests: the board's fixtures written as law files
//! (`controller.law_file`), each in a folder of its own that is removed
//! when the file is dropped.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};

use firmware::fixture::{lti_at_capacity, lti_sections_at_capacity};
use host::lti::LinearLaw;
use shared::control::lti::LtiForm;
use shared::control::LawParams;
use shared::Words;

/// The control period of the built-in scenario (10 kHz), the law's `dt`.
pub const PERIOD_S: f64 = 1e-4;

/// A law file in a unique temporary folder, removed on drop.
pub struct LawFile {
    dir: PathBuf,
    /// The file.
    pub path: PathBuf,
}

impl LawFile {
    /// `text` as `law.toml` in a folder no other test or run uses.
    pub fn write(text: &str) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let dir =
            std::env::temp_dir().join(format!("mill-law-{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed)));
        std::fs::create_dir_all(&dir).expect("a temporary folder");
        let path = dir.join("law.toml");
        std::fs::write(&path, text).expect("the law file written");
        Self { dir, path }
    }

    /// The board's law of `params` as a law file: a state space through
    /// [`LinearLaw::to_toml`], or sections as `sos` rows.
    pub fn of(params: &LawParams, comment: &str) -> Self {
        Self::write(&law_text(params, comment))
    }

    /// The state-space law at capacity (16 states, 4 inputs).
    pub fn states_at_capacity() -> Self {
        Self::of(&LawParams::Lti(lti_at_capacity()), "firmware::fixture::lti_at_capacity")
    }

    /// The first `k` band-pass sections of the fixture.
    pub fn sections(k: usize) -> Self {
        Self::of(&LawParams::Lti(lti_sections_at_capacity(k)), "firmware::fixture::lti_sections_at_capacity")
    }

    /// The `--set` that chooses it: `controller.law_file=PATH`.
    pub fn set(&self) -> String {
        format!("controller.law_file={}", self.path.display())
    }
}

impl Drop for LawFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The law file of `params` (its f32 values widened, so that it reads back
/// to the same board law).
pub fn law_text(params: &LawParams, comment: &str) -> String {
    match params {
        LawParams::Lti(l) => match &l.form {
            LtiForm::Sections(s) => {
                let names: Vec<String> = l.inputs.as_slice().iter().map(|x| format!("\"{}\"", x.as_str())).collect();
                let rows: Vec<String> = s
                    .as_slice()
                    .iter()
                    .map(|&[b0, b1, b2, a1, a2]| {
                        let row = [b0, b1, b2, 1.0, a1, a2].map(|x| format!("{:e}", f64::from(x)));
                        format!("[{}]", row.join(", "))
                    })
                    .collect();
                format!(
                    "# {comment}\ninputs = [{}]\ndt = {PERIOD_S:e}\ngain = {:e}\nsos = [\n    {},\n]\n",
                    names.join(", "),
                    f64::from(l.gain),
                    rows.join(",\n    ")
                )
            }
            LtiForm::StateSpace { .. } => state_space_text(params, comment),
        },
        _ => state_space_text(params, comment),
    }
}

fn state_space_text(params: &LawParams, comment: &str) -> String {
    LinearLaw::of(params, PERIOD_S).expect("a law, not off").to_toml(PERIOD_S, comment)
}
