//! `mill_stand.so`: the FMI 2.0 co-simulation functions over
//! [`host::fmu::Stand`] (`docs/fmu.md`), and beside them the FMI 3.0 ones
//! ([`fmi3`]) over the same slave: one library serves both descriptions.
//!
//! Every function checks its pointers, runs its body under `catch_unwind`
//! and answers with a status: a refused call is fmi2Error with its reason
//! sent to the importer's logger, a panic (a bug) is fmi2Fatal, never an
//! unwind into the importer. `unsafe` is here only, at the C boundary.

use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

pub use host::fmu::Saved;
use host::fmu::{Failure, Stand};

pub mod fmi3;

/// fmi2Status.
pub type Status = c_int;
/// fmi2OK.
pub const OK: Status = 0;
/// fmi2Warning.
pub const WARNING: Status = 1;
/// fmi2Discard.
pub const DISCARD: Status = 2;
/// fmi2Error.
pub const ERROR: Status = 3;
/// fmi2Fatal.
pub const FATAL: Status = 4;

/// fmi2Component: a boxed [`Instance`].
pub type Component = *mut c_void;
/// fmi2FMUstate: a boxed [`Saved`].
pub type FmuState = *mut c_void;

/// fmi2CallbackLogger (C variadic; called with the message as its format).
pub type Logger = unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...);

/// fmi2CallbackFunctions.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct CallbackFunctions {
    /// The logger.
    pub logger: Option<Logger>,
    /// allocateMemory (unused: canNotUseMemoryManagementFunctions).
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    /// freeMemory (unused).
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    /// stepFinished (unused: no asynchronous steps).
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, Status)>,
    /// The importer's pointer for the logger.
    pub component_environment: *mut c_void,
}

/// Where an instance's messages go: the FMI 2.0 callbacks or the FMI 3.0
/// logMessage callback.
#[derive(Clone, Copy)]
enum Sink {
    Fmi2(CallbackFunctions),
    Fmi3 { environment: *mut c_void, log: Option<fmi3::LogMessage> },
}

/// One instance: the slave and how to talk to the importer.
pub struct Instance {
    name: CString,
    sink: Sink,
    /// fmi2SetDebugLogging: also log the calls that succeed.
    debug: bool,
    stand: Stand,
}

impl Instance {
    fn log(&self, status: Status, category: &str, message: &str) {
        let category = CString::new(category).unwrap_or_default();
        match self.sink {
            Sink::Fmi2(callbacks) => {
                let Some(logger) = callbacks.logger else { return };
                // The message is the format itself, '%' doubled: importers whose
                // logger is not variadic (FMPy's ctypes callback) print the format
                // as it is, the others format it to the same text.
                let text = CString::new(message.replace('\0', " ").replace('%', "%%")).unwrap_or_default();
                // SAFETY: the importer gave this logger with the callbacks and keeps
                // it valid while the instance lives; every string is NUL-terminated
                // and outlives the call; the format has no conversion left, so no
                // variadic argument is read.
                unsafe {
                    logger(
                        callbacks.component_environment,
                        self.name.as_ptr(),
                        status,
                        category.as_ptr(),
                        text.as_ptr(),
                    );
                }
            }
            Sink::Fmi3 { environment, log } => {
                let Some(log) = log else { return };
                let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
                // SAFETY: the importer gave this callback at instantiation and
                // keeps it valid while the instance lives; both strings are
                // NUL-terminated and outlive the call (FMI 3.0: not variadic).
                unsafe { log(environment, status, category.as_ptr(), text.as_ptr()) }
            }
        }
    }

    /// Logs a failure and gives its status.
    fn fail(&self, what: &str, f: Failure) -> Status {
        let status = if f.fatal { FATAL } else { ERROR };
        let mut message = f.message;
        if let Sink::Fmi3 { .. } = self.sink {
            // The slave names the 2.0 calls in its phase messages; an FMI 3.0
            // importer made the 3.0 ones.
            for (two, three) in fmi3::CALL_NAMES {
                message = message.replace(two, three);
            }
        }
        self.log(status, "logStatusError", &format!("{what}: {message}"));
        status
    }
}

fn failure(message: impl Into<String>) -> Failure {
    Failure { fatal: false, message: message.into() }
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default()
}

/// Runs `body` on the instance behind `c`: its failure logged as fmi2Error
/// (fmi2Fatal), a panic caught as fmi2Fatal.
fn with(c: Component, what: &str, body: impl FnOnce(&mut Instance) -> Result<(), Failure>) -> Status {
    if c.is_null() {
        return ERROR;
    }
    // SAFETY: a non-null component is one fmi2Instantiate returned and
    // fmi2FreeInstance has not freed (the standard's contract with the
    // importer); FMI 2.0 calls on one instance never overlap.
    let inst = unsafe { &mut *(c as *mut Instance) };
    let result = catch_unwind(AssertUnwindSafe(|| body(&mut *inst)));
    match result {
        Ok(Ok(())) => {
            if inst.debug {
                inst.log(OK, "logAll", &format!("{what}: ok"));
            }
            OK
        }
        Ok(Err(f)) => inst.fail(what, f),
        Err(p) => {
            let f =
                Failure { fatal: true, message: format!("internal error (a bug, please report): {}", panic_text(&*p)) };
            inst.fail(what, f)
        }
    }
}

/// A slice from an importer's array of `n` elements (empty for n = 0).
///
/// # Safety
/// `p` must point to `n` readable elements when `n > 0`.
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Result<&'a [T], Failure> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(failure("a null array with a non-zero length"));
    }
    // SAFETY: the caller's contract: n readable elements at p.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// As [`slice`], writable.
///
/// # Safety
/// `p` must point to `n` writable elements when `n > 0`.
unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Result<&'a mut [T], Failure> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(failure("a null array with a non-zero length"));
    }
    // SAFETY: the caller's contract: n writable elements at p.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// The body of every getter of both FMI versions: `n_values` must equal
/// `nvr` (every variable is a scalar), each reference's value by `get`.
///
/// # Safety
/// `vr` holds `nvr` references and `values` has room for `n_values`.
unsafe fn get_each<T>(
    c: Component,
    what: &str,
    (vr, nvr): (*const c_uint, usize),
    (values, n_values): (*mut T, usize),
    get: impl Fn(&mut Stand, u32) -> Result<T, Failure>,
) -> Status {
    with(c, what, |i| {
        scalars(nvr, n_values)?;
        // SAFETY: the caller's contract on the arrays.
        let (vr, values) = unsafe { (slice(vr, nvr)?, slice_mut(values, n_values)?) };
        for (r, v) in vr.iter().zip(values.iter_mut()) {
            *v = get(&mut i.stand, *r)?;
        }
        Ok(())
    })
}

/// The body of every setter of both FMI versions, as [`get_each`].
///
/// # Safety
/// `vr` holds `nvr` references and `values` `n_values` values.
unsafe fn set_each<T: Copy>(
    c: Component,
    what: &str,
    (vr, nvr): (*const c_uint, usize),
    (values, n_values): (*const T, usize),
    set: impl Fn(&mut Stand, u32, T) -> Result<(), Failure>,
) -> Status {
    with(c, what, |i| {
        scalars(nvr, n_values)?;
        // SAFETY: the caller's contract on the arrays.
        let (vr, values) = unsafe { (slice(vr, nvr)?, slice(values, n_values)?) };
        for (r, v) in vr.iter().zip(values) {
            set(&mut i.stand, *r, *v)?;
        }
        Ok(())
    })
}

/// Scalars only: one value per value reference.
fn scalars(nvr: usize, n_values: usize) -> Result<(), Failure> {
    if nvr == n_values {
        Ok(())
    } else {
        Err(failure(format!("{nvr} value references and {n_values} values: every variable is a scalar")))
    }
}

/// A C string of the importer, or `None` for null.
///
/// # Safety
/// `p` must be null or point to a NUL-terminated string.
unsafe fn text(p: *const c_char) -> Option<String> {
    if p.is_null() {
        return None;
    }
    // SAFETY: the caller's contract: NUL-terminated.
    Some(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

/// The folder of a `fmuResourceLocation` URI (`file:///a/b`, `file:/a/b`,
/// `file://localhost/a/b`, percent-encoded) or a plain path.
pub fn resource_dir(uri: &str) -> PathBuf {
    let path = match uri.strip_prefix("file:") {
        Some(rest) => {
            let rest = rest.strip_prefix("//localhost").unwrap_or(rest);
            let rest = if let Some(r) = rest.strip_prefix("//") { r } else { rest };
            if rest.starts_with('/') {
                rest.to_owned()
            } else {
                format!("/{rest}")
            }
        }
        None => uri.to_owned(),
    };
    let bytes = path.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = |b: u8| (b as char).to_digit(16);
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            if let (Some(h), Some(l)) = (hex(bytes[i + 1]), hex(bytes[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    PathBuf::from(String::from_utf8_lossy(&out).into_owned())
}

/// fmi2GetTypesPlatform.
#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// fmi2GetVersion.
#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// fmi2Instantiate: a co-simulation instance of the scenario in the
/// resources; null (with the reason logged) on any failure.
///
/// # Safety
/// The strings are null or NUL-terminated; `functions` is null or points to
/// callbacks valid for the instance's life (FMI 2.0).
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> Component {
    // SAFETY: the caller's contract on `functions`; copied, since nothing
    // promises the struct itself outlives this call.
    let callbacks = unsafe { functions.as_ref() }.copied().unwrap_or(CallbackFunctions {
        logger: None,
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    });
    // SAFETY: the caller's contract on the strings.
    let (name, guid, resources) = unsafe { (text(instance_name), text(guid), text(resource_location)) };
    let name = name.unwrap_or_else(|| "mill_stand".into());
    let made = catch_unwind(AssertUnwindSafe(|| {
        if fmu_type != 1 {
            return Err(failure(format!(
                "fmuType {fmu_type}: this FMU is for co-simulation only (fmi2CoSimulation = 1)"
            )));
        }
        let guid = guid.ok_or_else(|| failure("no GUID given"))?;
        let resources =
            resources.ok_or_else(|| failure("no fmuResourceLocation given (the FMU's resources/ folder)"))?;
        Stand::from_resources(&resource_dir(&resources), &guid)
    }));
    let mut inst = Instance {
        name: CString::new(name.replace('\0', " ")).unwrap_or_default(),
        sink: Sink::Fmi2(callbacks),
        debug: logging_on != 0,
        stand: Stand::new(Default::default(), ""),
    };
    match made {
        Ok(Ok(stand)) => {
            inst.stand = stand;
            Box::into_raw(Box::new(inst)) as Component
        }
        Ok(Err(f)) => {
            inst.fail("fmi2Instantiate", f);
            std::ptr::null_mut()
        }
        Err(p) => {
            inst.fail(
                "fmi2Instantiate",
                Failure { fatal: true, message: format!("internal error: {}", panic_text(&*p)) },
            );
            std::ptr::null_mut()
        }
    }
}

/// fmi2FreeInstance.
#[no_mangle]
pub extern "C" fn fmi2FreeInstance(c: Component) {
    if c.is_null() {
        return;
    }
    // SAFETY: a component of fmi2Instantiate, freed once (the importer's
    // contract); dropping it runs no importer code.
    let inst = unsafe { Box::from_raw(c as *mut Instance) };
    let _ = catch_unwind(AssertUnwindSafe(move || drop(inst)));
}

/// fmi2SetDebugLogging: `logging_on` logs every call; the categories are
/// the two of the description, both on together.
#[no_mangle]
pub extern "C" fn fmi2SetDebugLogging(
    c: Component,
    logging_on: c_int,
    _n: usize,
    _categories: *const *const c_char,
) -> Status {
    with(c, "fmi2SetDebugLogging", |i| {
        i.debug = logging_on != 0;
        Ok(())
    })
}

/// fmi2SetupExperiment (the tolerance and the stop time are not needed: the
/// step is fixed and the plant runs on).
#[no_mangle]
pub extern "C" fn fmi2SetupExperiment(
    c: Component,
    _tolerance_defined: c_int,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: c_int,
    _stop_time: f64,
) -> Status {
    with(c, "fmi2SetupExperiment", |i| i.stand.setup_experiment(start_time))
}

/// fmi2EnterInitializationMode.
#[no_mangle]
pub extern "C" fn fmi2EnterInitializationMode(c: Component) -> Status {
    with(c, "fmi2EnterInitializationMode", |i| i.stand.enter_initialization())
}

/// fmi2ExitInitializationMode.
#[no_mangle]
pub extern "C" fn fmi2ExitInitializationMode(c: Component) -> Status {
    with(c, "fmi2ExitInitializationMode", |i| i.stand.exit_initialization())
}

/// fmi2Terminate.
#[no_mangle]
pub extern "C" fn fmi2Terminate(c: Component) -> Status {
    with(c, "fmi2Terminate", |i| i.stand.terminate())
}

/// fmi2Reset.
#[no_mangle]
pub extern "C" fn fmi2Reset(c: Component) -> Status {
    with(c, "fmi2Reset", |i| {
        i.stand.reset();
        Ok(())
    })
}

/// fmi2GetReal.
///
/// # Safety
/// `vr` holds `nvr` references and `value` has room for `nvr` reals.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(c: Component, vr: *const c_uint, nvr: usize, value: *mut f64) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { get_each(c, "fmi2GetReal", (vr, nvr), (value, nvr), |s, r| s.get_real(r)) }
}

/// fmi2GetInteger (integers and enumerations).
///
/// # Safety
/// As [`fmi2GetReal`].
#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(c: Component, vr: *const c_uint, nvr: usize, value: *mut c_int) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { get_each(c, "fmi2GetInteger", (vr, nvr), (value, nvr), |s, r| s.get_integer(r)) }
}

/// fmi2GetBoolean: the FMU has no Boolean variable.
///
/// # Safety
/// As [`fmi2GetReal`].
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(c: Component, vr: *const c_uint, nvr: usize, _value: *mut c_int) -> Status {
    // SAFETY: the caller's contract on the array.
    with(c, "fmi2GetBoolean", |_| none_of("Boolean", unsafe { slice(vr, nvr)? }))
}

/// fmi2GetString: the FMU has no String variable.
///
/// # Safety
/// As [`fmi2GetReal`].
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: Component,
    vr: *const c_uint,
    nvr: usize,
    _value: *mut *const c_char,
) -> Status {
    // SAFETY: the caller's contract on the array.
    with(c, "fmi2GetString", |_| none_of("String", unsafe { slice(vr, nvr)? }))
}

fn none_of(ty: &str, vr: &[c_uint]) -> Result<(), Failure> {
    match vr.first() {
        Some(r) => {
            Err(failure(format!("no {ty} variable has value reference {r} (the FMU has Real and Integer ones)")))
        }
        None => Ok(()),
    }
}

/// fmi2SetReal: inputs (finite) and Real parameters (in range, before the
/// initialization ends).
///
/// # Safety
/// `vr` and `value` hold `nvr` elements.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(c: Component, vr: *const c_uint, nvr: usize, value: *const f64) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { set_each(c, "fmi2SetReal", (vr, nvr), (value, nvr), |s, r, v| s.set_real(r, v)) }
}

/// fmi2SetInteger: Integer and enumeration parameters.
///
/// # Safety
/// As [`fmi2SetReal`].
#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(c: Component, vr: *const c_uint, nvr: usize, value: *const c_int) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { set_each(c, "fmi2SetInteger", (vr, nvr), (value, nvr), |s, r, v| s.set_integer(r, v)) }
}

/// fmi2SetBoolean: the FMU has no Boolean variable.
///
/// # Safety
/// As [`fmi2SetReal`].
#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(c: Component, vr: *const c_uint, nvr: usize, _value: *const c_int) -> Status {
    // SAFETY: the caller's contract on the array.
    with(c, "fmi2SetBoolean", |_| none_of("Boolean", unsafe { slice(vr, nvr)? }))
}

/// fmi2SetString: the FMU has no String variable.
///
/// # Safety
/// As [`fmi2SetReal`].
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: Component,
    vr: *const c_uint,
    nvr: usize,
    _value: *const *const c_char,
) -> Status {
    // SAFETY: the caller's contract on the array.
    with(c, "fmi2SetString", |_| none_of("String", unsafe { slice(vr, nvr)? }))
}

/// The body of fmi2GetFMUstate and its FMI 3.0 twin, reporting as `what`.
///
/// # Safety
/// As fmi2GetFMUstate.
pub(crate) unsafe fn get_fmu_state(what: &str, c: Component, state: *mut FmuState) -> Status {
    with(c, what, |i| {
        if state.is_null() {
            return Err(failure("a null FMUstate pointer"));
        }
        let saved = i.stand.save();
        // SAFETY: `state` is non-null and points to a state slot; a
        // non-null state in it is one this library boxed.
        unsafe {
            if (*state).is_null() {
                *state = Box::into_raw(Box::new(saved)) as FmuState;
            } else {
                *((*state) as *mut Saved) = saved;
            }
        }
        Ok(())
    })
}

/// fmi2GetFMUstate: a new state, or the given one overwritten.
///
/// # Safety
/// `state` points to null or to a state of this FMU.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: Component, state: *mut FmuState) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { get_fmu_state("fmi2GetFMUstate", c, state) }
}

/// The state behind an FMUstate.
///
/// # Safety
/// `state` is null or a state this library made and has not freed.
unsafe fn saved<'a>(state: FmuState) -> Result<&'a Saved, Failure> {
    // SAFETY: the caller's contract.
    unsafe { (state as *const Saved).as_ref() }.ok_or_else(|| failure("a null FMUstate"))
}

/// The body of fmi2SetFMUstate and its FMI 3.0 twin, reporting as `what`.
///
/// # Safety
/// As fmi2SetFMUstate.
pub(crate) unsafe fn set_fmu_state(what: &str, c: Component, state: FmuState) -> Status {
    // SAFETY: the caller's contract on `state`.
    with(c, what, |i| i.stand.restore(unsafe { saved(state)? }))
}

/// fmi2SetFMUstate.
///
/// # Safety
/// `state` is a state of this FMU not yet freed.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: Component, state: FmuState) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { set_fmu_state("fmi2SetFMUstate", c, state) }
}

/// The body of fmi2FreeFMUstate and its FMI 3.0 twin, reporting as `what`.
///
/// # Safety
/// As fmi2FreeFMUstate.
pub(crate) unsafe fn free_fmu_state(what: &str, c: Component, state: *mut FmuState) -> Status {
    with(c, what, |_| {
        // SAFETY: the caller's contract: a state slot holding null or a
        // state boxed here, freed once and nulled.
        unsafe {
            if !state.is_null() && !(*state).is_null() {
                drop(Box::from_raw((*state) as *mut Saved));
                *state = std::ptr::null_mut();
            }
        }
        Ok(())
    })
}

/// fmi2FreeFMUstate.
///
/// # Safety
/// `state` points to null or to a state of this FMU.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: Component, state: *mut FmuState) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { free_fmu_state("fmi2FreeFMUstate", c, state) }
}

/// The body of fmi2SerializedFMUstateSize and its FMI 3.0 twin, reporting as `what`.
///
/// # Safety
/// As fmi2SerializedFMUstateSize.
pub(crate) unsafe fn serialized_size(what: &str, c: Component, state: FmuState, size: *mut usize) -> Status {
    with(c, what, |_| {
        // SAFETY: the caller's contract on `state` and `size`.
        let (s, size) = unsafe { (saved(state)?, size.as_mut()) };
        *size.ok_or_else(|| failure("a null size pointer"))? = s.to_bytes().len();
        Ok(())
    })
}

/// fmi2SerializedFMUstateSize.
///
/// # Safety
/// `state` is a state of this FMU; `size` is writable.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(c: Component, state: FmuState, size: *mut usize) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { serialized_size("fmi2SerializedFMUstateSize", c, state, size) }
}

/// The body of fmi2SerializeFMUstate and its FMI 3.0 twin, reporting as `what`.
///
/// # Safety
/// As fmi2SerializeFMUstate.
pub(crate) unsafe fn serialize(what: &str, c: Component, state: FmuState, bytes: *mut u8, size: usize) -> Status {
    with(c, what, |_| {
        // SAFETY: the caller's contract on `state` and the buffer.
        let (s, out) = unsafe { (saved(state)?, slice_mut(bytes, size)?) };
        let b = s.to_bytes();
        if b.len() > out.len() {
            return Err(failure(format!("{size} bytes given, {} needed (fmi2SerializedFMUstateSize)", b.len())));
        }
        out[..b.len()].copy_from_slice(&b);
        Ok(())
    })
}

/// fmi2SerializeFMUstate.
///
/// # Safety
/// `state` is a state of this FMU; `bytes` has room for `size` bytes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(c: Component, state: FmuState, bytes: *mut u8, size: usize) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { serialize("fmi2SerializeFMUstate", c, state, bytes, size) }
}

/// The body of fmi2DeSerializeFMUstate and its FMI 3.0 twin, reporting as `what`.
///
/// # Safety
/// As fmi2DeSerializeFMUstate.
pub(crate) unsafe fn deserialize(
    what: &str,
    c: Component,
    bytes: *const u8,
    size: usize,
    state: *mut FmuState,
) -> Status {
    with(c, what, |_| {
        // SAFETY: the caller's contract on the buffer.
        let s = Saved::from_bytes(unsafe { slice(bytes, size)? })?;
        if state.is_null() {
            return Err(failure("a null FMUstate pointer"));
        }
        // SAFETY: `state` is a non-null slot; an old state in it is one of ours.
        unsafe {
            if (*state).is_null() {
                *state = Box::into_raw(Box::new(s)) as FmuState;
            } else {
                *((*state) as *mut Saved) = s;
            }
        }
        Ok(())
    })
}

/// fmi2DeSerializeFMUstate.
///
/// # Safety
/// `bytes` holds `size` bytes; `state` points to a state slot.
#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: Component,
    bytes: *const u8,
    size: usize,
    state: *mut FmuState,
) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { deserialize("fmi2DeSerializeFMUstate", c, bytes, size, state) }
}

/// fmi2GetDirectionalDerivative: not provided (the description says so).
#[no_mangle]
pub extern "C" fn fmi2GetDirectionalDerivative(
    c: Component,
    _unknown: *const c_uint,
    _nu: usize,
    _known: *const c_uint,
    _nk: usize,
    _dv_known: *const f64,
    _dv_unknown: *mut f64,
) -> Status {
    with(c, "fmi2GetDirectionalDerivative", |_| Err(failure("not provided (providesDirectionalDerivative=false)")))
}

/// fmi2SetRealInputDerivatives: inputs are held, not interpolated.
#[no_mangle]
pub extern "C" fn fmi2SetRealInputDerivatives(
    c: Component,
    _vr: *const c_uint,
    _nvr: usize,
    _order: *const c_int,
    _value: *const f64,
) -> Status {
    with(c, "fmi2SetRealInputDerivatives", |_| Err(failure("inputs are held over a step (canInterpolateInputs=false)")))
}

/// fmi2GetRealOutputDerivatives: not provided.
#[no_mangle]
pub extern "C" fn fmi2GetRealOutputDerivatives(
    c: Component,
    _vr: *const c_uint,
    _nvr: usize,
    _order: *const c_int,
    _value: *mut f64,
) -> Status {
    with(c, "fmi2GetRealOutputDerivatives", |_| Err(failure("not provided (maxOutputDerivativeOrder=0)")))
}

/// fmi2DoStep: a whole number of control periods, inputs held.
#[no_mangle]
pub extern "C" fn fmi2DoStep(c: Component, t: f64, h: f64, _no_set_state_prior: c_int) -> Status {
    with(c, "fmi2DoStep", |i| i.stand.do_step(t, h))
}

/// fmi2CancelStep: steps are synchronous, there is nothing to cancel.
#[no_mangle]
pub extern "C" fn fmi2CancelStep(c: Component) -> Status {
    with(c, "fmi2CancelStep", |_| Err(failure("steps are synchronous (canRunAsynchronuously=false)")))
}

/// fmi2GetStatus: no asynchronous step, so no status to ask for.
#[no_mangle]
pub extern "C" fn fmi2GetStatus(c: Component, _kind: c_int, _value: *mut Status) -> Status {
    discard(c)
}

/// fmi2GetRealStatus: fmi2LastSuccessfulTime (kind 2) is the current time.
///
/// # Safety
/// `value` is null or writable.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: Component, kind: c_int, value: *mut f64) -> Status {
    if kind != 2 {
        return discard(c);
    }
    with(c, "fmi2GetRealStatus", |i| {
        // SAFETY: the caller's contract on `value`.
        *unsafe { value.as_mut() }.ok_or_else(|| failure("a null value pointer"))? = i.stand.time_s();
        Ok(())
    })
}

/// fmi2GetIntegerStatus: none.
#[no_mangle]
pub extern "C" fn fmi2GetIntegerStatus(c: Component, _kind: c_int, _value: *mut c_int) -> Status {
    discard(c)
}

/// fmi2GetBooleanStatus: fmi2Terminated (kind 3) is false, the slave never asks to stop.
///
/// # Safety
/// `value` is null or writable.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: Component, kind: c_int, value: *mut c_int) -> Status {
    if kind != 3 {
        return discard(c);
    }
    with(c, "fmi2GetBooleanStatus", |_| {
        // SAFETY: the caller's contract on `value`.
        *unsafe { value.as_mut() }.ok_or_else(|| failure("a null value pointer"))? = 0;
        Ok(())
    })
}

/// fmi2GetStringStatus: none.
#[no_mangle]
pub extern "C" fn fmi2GetStringStatus(c: Component, _kind: c_int, _value: *mut *const c_char) -> Status {
    discard(c)
}

fn discard(c: Component) -> Status {
    if c.is_null() {
        ERROR
    } else {
        DISCARD
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uris() {
        assert_eq!(resource_dir("file:///tmp/a%20b/resources"), PathBuf::from("/tmp/a b/resources"));
        assert_eq!(resource_dir("file:/tmp/x"), PathBuf::from("/tmp/x"));
        assert_eq!(resource_dir("file://localhost/tmp/x"), PathBuf::from("/tmp/x"));
        assert_eq!(resource_dir("/tmp/x%"), PathBuf::from("/tmp/x%"));
    }

    #[test]
    fn null_components_are_refused_not_dereferenced() {
        assert_eq!(fmi2DoStep(std::ptr::null_mut(), 0.0, 1e-4, 0), ERROR);
        assert_eq!(fmi2Terminate(std::ptr::null_mut()), ERROR);
        fmi2FreeInstance(std::ptr::null_mut());
    }
}
