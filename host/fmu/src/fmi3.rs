//! The FMI 3.0 co-simulation functions, beside the FMI 2.0 ones and over
//! the same [`Stand`] (`docs/fmu.md`, `mill-host fmu --fmi 3`).
//!
//! Thin wrappers: the slave, its phases, its checks and its messages are
//! the 2.0 side's; only the C signatures differ (`fmi3DoStep`'s
//! out-parameters, `nValues`, Int32 integers and Int64 enumerations, a
//! non-variadic logger). Every function of `fmi3Functions.h` is exported,
//! as the standard asks (FMPy loads them all); those the description does
//! not offer (model exchange, scheduled execution, event mode, clocks,
//! derivatives, configuration mode, the types the FMU has no variable of)
//! answer fmi3Error with the reason logged.

use std::ffi::{c_char, c_uint, c_void, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use host::fmu::{variable, Failure, Phase, Stand, Type, TIME_VR};

use crate::{
    deserialize, failure, free_fmu_state, get_each, get_fmu_state, none_of, panic_text, resource_dir, serialize,
    serialized_size, set_each, set_fmu_state, slice, text, with, Component, FmuState, Instance, Sink, Status,
};

/// The 2.0 calls the slave's messages may name, and their 3.0 counterparts.
pub(crate) const CALL_NAMES: [(&str, &str); 6] = [
    ("fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize"),
    ("fmi2SetupExperiment", "fmi3EnterInitializationMode"),
    ("fmi2EnterInitializationMode", "fmi3EnterInitializationMode"),
    ("fmi2ExitInitializationMode", "fmi3ExitInitializationMode"),
    ("fmi2Terminate", "fmi3Terminate"),
    ("fmi2DoStep", "fmi3DoStep"),
];

/// fmi3LogMessageCallback.
pub type LogMessage = unsafe extern "C" fn(*mut c_void, Status, *const c_char, *const c_char);

/// fmi3IntermediateUpdateCallback (unused: providesIntermediateUpdate=false).
pub type IntermediateUpdate = unsafe extern "C" fn(*mut c_void, f64, bool, bool, bool, bool, *mut bool, *mut f64);

/// fmi3GetVersion.
#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// fmi3SetDebugLogging: `logging_on` logs every call.
#[no_mangle]
pub extern "C" fn fmi3SetDebugLogging(
    instance: Component,
    logging_on: bool,
    _n: usize,
    _categories: *const *const c_char,
) -> Status {
    with(instance, "fmi3SetDebugLogging", |i| {
        i.debug = logging_on;
        Ok(())
    })
}

/// Logs a refused instantiation through the importer's callback.
fn refuse_instance(name: Option<String>, environment: *mut c_void, log: Option<LogMessage>, what: &str, f: Failure) {
    let inst = Instance {
        name: CString::new(name.unwrap_or_else(|| "mill_stand".into()).replace('\0', " ")).unwrap_or_default(),
        sink: Sink::Fmi3 { environment, log },
        debug: false,
        stand: Stand::new(Default::default(), ""),
    };
    inst.fail(what, f);
}

/// fmi3InstantiateCoSimulation: an instance of the scenario in the
/// resources; null (with the reason logged) on any failure.
///
/// # Safety
/// The strings are null or NUL-terminated; `log_message` stays valid for
/// the instance's life (FMI 3.0).
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: *const c_char,
    instantiation_token: *const c_char,
    resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate_variables: *const c_uint,
    _n_required_intermediate_variables: usize,
    instance_environment: *mut c_void,
    log_message: Option<LogMessage>,
    _intermediate_update: Option<IntermediateUpdate>,
) -> Component {
    // SAFETY: the caller's contract on the strings.
    let (name, token, resources) = unsafe { (text(instance_name), text(instantiation_token), text(resource_path)) };
    let made = catch_unwind(AssertUnwindSafe(|| {
        if event_mode_used {
            return Err(failure("eventModeUsed: this FMU has no event mode (hasEventMode=false)"));
        }
        let token = token.ok_or_else(|| failure("no instantiationToken given"))?;
        let resources = resources.ok_or_else(|| failure("no resourcePath given (the FMU's resources/ folder)"))?;
        Stand::from_resources(&resource_dir(&resources), &token)
    }));
    let what = "fmi3InstantiateCoSimulation";
    match made {
        Ok(Ok(stand)) => {
            let inst = Instance {
                name: CString::new(name.unwrap_or_else(|| "mill_stand".into()).replace('\0', " ")).unwrap_or_default(),
                sink: Sink::Fmi3 { environment: instance_environment, log: log_message },
                debug: logging_on,
                stand,
            };
            Box::into_raw(Box::new(inst)) as Component
        }
        Ok(Err(f)) => {
            refuse_instance(name, instance_environment, log_message, what, f);
            std::ptr::null_mut()
        }
        Err(p) => {
            let f = Failure { fatal: true, message: format!("internal error: {}", panic_text(&*p)) };
            refuse_instance(name, instance_environment, log_message, what, f);
            std::ptr::null_mut()
        }
    }
}

/// The body of the instantiations this FMU does not offer: the refusal
/// logged (a panic in the logging swallowed), null returned.
///
/// # Safety
/// `instance_name` is null or NUL-terminated; `log` is callable.
unsafe fn not_offered(
    instance_name: *const c_char,
    environment: *mut c_void,
    log: Option<LogMessage>,
    what: &str,
) -> Component {
    // SAFETY: the caller's contract: null or NUL-terminated.
    let name = unsafe { text(instance_name) };
    let f = failure("this FMU is for co-simulation only (the plant keeps its own integrator)");
    let _ = catch_unwind(AssertUnwindSafe(|| refuse_instance(name, environment, log, what, f)));
    std::ptr::null_mut()
}

/// fmi3InstantiateModelExchange: not offered (co-simulation only).
///
/// # Safety
/// `instance_name` is null or NUL-terminated; `log_message` is callable.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: Option<LogMessage>,
) -> Component {
    // SAFETY: the caller's contract, passed on.
    unsafe { not_offered(instance_name, instance_environment, log_message, "fmi3InstantiateModelExchange") }
}

/// fmi3InstantiateScheduledExecution: not offered (co-simulation only).
///
/// # Safety
/// `instance_name` is null or NUL-terminated; `log_message` is callable.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: Option<LogMessage>,
    _clock_update: *const c_void,
    _lock_preemption: *const c_void,
    _unlock_preemption: *const c_void,
) -> Component {
    // SAFETY: the caller's contract, passed on.
    unsafe { not_offered(instance_name, instance_environment, log_message, "fmi3InstantiateScheduledExecution") }
}

/// fmi3FreeInstance.
#[no_mangle]
pub extern "C" fn fmi3FreeInstance(instance: Component) {
    crate::fmi2FreeInstance(instance)
}

/// fmi3EnterInitializationMode: the start time is the plant's t = 0 (what
/// fmi2SetupExperiment gives on the 2.0 side); tolerance and stop time
/// have no use.
#[no_mangle]
pub extern "C" fn fmi3EnterInitializationMode(
    instance: Component,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: bool,
    _stop_time: f64,
) -> Status {
    with(instance, "fmi3EnterInitializationMode", |i| {
        if i.stand.phase() == Phase::Instantiated {
            i.stand.setup_experiment(start_time)?;
        }
        i.stand.enter_initialization()
    })
}

/// fmi3ExitInitializationMode.
#[no_mangle]
pub extern "C" fn fmi3ExitInitializationMode(instance: Component) -> Status {
    with(instance, "fmi3ExitInitializationMode", |i| i.stand.exit_initialization())
}

/// fmi3Terminate.
#[no_mangle]
pub extern "C" fn fmi3Terminate(instance: Component) -> Status {
    with(instance, "fmi3Terminate", |i| i.stand.terminate())
}

/// fmi3Reset.
#[no_mangle]
pub extern "C" fn fmi3Reset(instance: Component) -> Status {
    with(instance, "fmi3Reset", |i| {
        i.stand.reset();
        Ok(())
    })
}

/// The value reference must be a variable accessed with the functions of
/// `want` (Float64, Int32, or Int64 for the enumerations).
fn typed(vr: u32, want: &str) -> Result<(), Failure> {
    let v = variable(vr).ok_or_else(|| failure(format!("no variable has value reference {vr}")))?;
    let (ty, accessor) = match v.ty {
        Type::Real => ("a Float64", "Float64"),
        Type::Integer => ("an Int32", "Int32"),
        Type::Enumeration(_) => ("an enumeration", "Int64"),
    };
    if accessor == want {
        Ok(())
    } else {
        Err(failure(format!("{} is {ty}: it is accessed with fmi3Get{accessor}/fmi3Set{accessor}", v.name)))
    }
}

/// The getters and setters of the types the FMU has variables of: each
/// checks the reference's type, then calls the slave through
/// [`get_each`]/[`set_each`].
macro_rules! accessors {
    ($($doc:literal $name:ident: $each:ident($value:ty) |$s:ident, $r:ident $(, $v:ident)?| $body:block)*) => {$(
        #[doc = concat!("`", stringify!($name), "`: ", $doc)]
        ///
        /// # Safety
        /// `vr` holds `nvr` references and `values` `n_values` values.
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            instance: Component,
            vr: *const c_uint,
            nvr: usize,
            values: $value,
            n_values: usize,
        ) -> Status {
            // SAFETY: the caller's contract, passed on.
            unsafe { $each(instance, stringify!($name), (vr, nvr), (values, n_values), |$s, $r $(, $v)?| $body) }
        }
    )*};
}

accessors! {
    "the time, the outputs, the inputs and the Float64 parameters."
    fmi3GetFloat64: get_each(*mut f64) |s, r| {
        if r == TIME_VR {
            return Ok(s.time_s());
        }
        typed(r, "Float64")?;
        s.get_real(r)
    }
    "inputs (finite) and Float64 parameters."
    fmi3SetFloat64: set_each(*const f64) |s, r, v| {
        if r == TIME_VR {
            return Err(failure("time is the independent variable: it cannot be set"));
        }
        typed(r, "Float64")?;
        s.set_real(r, v)
    }
    "the Integer parameters."
    fmi3GetInt32: get_each(*mut i32) |s, r| {
        typed(r, "Int32")?;
        s.get_integer(r)
    }
    "the Integer parameters."
    fmi3SetInt32: set_each(*const i32) |s, r, v| {
        typed(r, "Int32")?;
        s.set_integer(r, v)
    }
    "the enumerations (FMI 3.0 accesses them as Int64)."
    fmi3GetInt64: get_each(*mut i64) |s, r| {
        typed(r, "Int64")?;
        s.get_integer(r).map(i64::from)
    }
    "the enumerations."
    fmi3SetInt64: set_each(*const i64) |s, r, v| {
        typed(r, "Int64")?;
        let item = i32::try_from(v).map_err(|_| failure(format!("value reference {r} = {v}: no such item")))?;
        s.set_integer(r, item)
    }
}

/// Getters and setters of the types the FMU has no variable of: an empty
/// call succeeds, any value reference is refused.
macro_rules! no_variable_of {
    ($($name:ident, $ty:literal, $value:ty;)*) => {$(
        #[doc = concat!("`", stringify!($name), "`: the FMU has no ", $ty, " variable.")]
        ///
        /// # Safety
        /// `vr` holds `nvr` value references.
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            instance: Component,
            vr: *const c_uint,
            nvr: usize,
            _values: $value,
            _n_values: usize,
        ) -> Status {
            // SAFETY: the caller's contract on the array.
            with(instance, stringify!($name), |_| none_of($ty, unsafe { slice(vr, nvr)? }))
        }
    )*};
}

no_variable_of! {
    fmi3GetFloat32, "Float32", *mut f32;
    fmi3SetFloat32, "Float32", *const f32;
    fmi3GetInt8, "Int8", *mut i8;
    fmi3SetInt8, "Int8", *const i8;
    fmi3GetUInt8, "UInt8", *mut u8;
    fmi3SetUInt8, "UInt8", *const u8;
    fmi3GetInt16, "Int16", *mut i16;
    fmi3SetInt16, "Int16", *const i16;
    fmi3GetUInt16, "UInt16", *mut u16;
    fmi3SetUInt16, "UInt16", *const u16;
    fmi3GetUInt32, "UInt32", *mut u32;
    fmi3SetUInt32, "UInt32", *const u32;
    fmi3GetUInt64, "UInt64", *mut u64;
    fmi3SetUInt64, "UInt64", *const u64;
    fmi3GetBoolean, "Boolean", *mut u8;
    fmi3SetBoolean, "Boolean", *const u8;
    fmi3GetString, "String", *mut *const c_char;
    fmi3SetString, "String", *const *const c_char;
}

/// fmi3GetBinary: the FMU has no Binary variable.
///
/// # Safety
/// `vr` holds `nvr` value references.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetBinary(
    instance: Component,
    vr: *const c_uint,
    nvr: usize,
    _value_sizes: *mut usize,
    _values: *mut *const u8,
    _n_values: usize,
) -> Status {
    // SAFETY: the caller's contract on the array.
    with(instance, "fmi3GetBinary", |_| none_of("Binary", unsafe { slice(vr, nvr)? }))
}

/// fmi3SetBinary: the FMU has no Binary variable.
///
/// # Safety
/// `vr` holds `nvr` value references.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetBinary(
    instance: Component,
    vr: *const c_uint,
    nvr: usize,
    _value_sizes: *const usize,
    _values: *const *const u8,
    _n_values: usize,
) -> Status {
    // SAFETY: the caller's contract on the array.
    with(instance, "fmi3SetBinary", |_| none_of("Binary", unsafe { slice(vr, nvr)? }))
}

/// fmi3GetFMUState.
///
/// # Safety
/// As `fmi2GetFMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetFMUState(instance: Component, state: *mut FmuState) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { get_fmu_state("fmi3GetFMUState", instance, state) }
}

/// fmi3SetFMUState.
///
/// # Safety
/// As `fmi2SetFMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetFMUState(instance: Component, state: FmuState) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { set_fmu_state("fmi3SetFMUState", instance, state) }
}

/// fmi3FreeFMUState.
///
/// # Safety
/// As `fmi2FreeFMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi3FreeFMUState(instance: Component, state: *mut FmuState) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { free_fmu_state("fmi3FreeFMUState", instance, state) }
}

/// fmi3SerializedFMUStateSize.
///
/// # Safety
/// As `fmi2SerializedFMUstateSize`.
#[no_mangle]
pub unsafe extern "C" fn fmi3SerializedFMUStateSize(instance: Component, state: FmuState, size: *mut usize) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { serialized_size("fmi3SerializedFMUStateSize", instance, state, size) }
}

/// fmi3SerializeFMUState.
///
/// # Safety
/// As `fmi2SerializeFMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi3SerializeFMUState(
    instance: Component,
    state: FmuState,
    bytes: *mut u8,
    size: usize,
) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { serialize("fmi3SerializeFMUState", instance, state, bytes, size) }
}

/// fmi3DeserializeFMUState.
///
/// # Safety
/// As `fmi2DeSerializeFMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi3DeserializeFMUState(
    instance: Component,
    bytes: *const u8,
    size: usize,
    state: *mut FmuState,
) -> Status {
    // SAFETY: the caller's contract, passed on.
    unsafe { deserialize("fmi3DeserializeFMUState", instance, bytes, size, state) }
}

/// fmi3DoStep: a whole number of control periods, inputs held. The slave
/// never returns early, needs no event handling and never asks to stop;
/// `lastSuccessfulTime` is its time after the call (the step's end, or
/// where it stood when the step was refused or failed).
///
/// # Safety
/// The four out-pointers are writable.
#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    instance: Component,
    t: f64,
    h: f64,
    _no_set_fmu_state_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> Status {
    with(instance, "fmi3DoStep", |i| {
        if event_handling_needed.is_null()
            || terminate_simulation.is_null()
            || early_return.is_null()
            || last_successful_time.is_null()
        {
            return Err(failure("a null out-parameter pointer"));
        }
        let result = i.stand.do_step(t, h);
        // SAFETY: non-null, writable (the caller's contract).
        unsafe {
            *event_handling_needed = false;
            *terminate_simulation = false;
            *early_return = false;
            *last_successful_time = i.stand.time_s();
        }
        result
    })
}

/// Functions of interface types, modes and features the description does
/// not offer: fmi3Error with the reason.
macro_rules! not_offered {
    ($($name:ident($($arg:ident: $ty:ty),*) $why:literal;)*) => {$(
        #[doc = concat!("`", stringify!($name), "`: not offered (", $why, ").")]
        #[no_mangle]
        pub extern "C" fn $name(instance: Component, $($arg: $ty),*) -> Status {
            with(instance, stringify!($name), |_| Err(failure(concat!("not offered: ", $why))))
        }
    )*};
}

not_offered! {
    fmi3EnterEventMode() "hasEventMode=false";
    fmi3EnterStepMode() "hasEventMode=false: the instance is in step mode after fmi3ExitInitializationMode";
    fmi3UpdateDiscreteStates(_a: *mut bool, _b: *mut bool, _c: *mut bool, _d: *mut bool, _e: *mut bool, _f: *mut f64)
        "hasEventMode=false";
    fmi3EvaluateDiscreteStates() "providesEvaluateDiscreteStates=false";
    fmi3EnterConfigurationMode() "the FMU has no structural parameter";
    fmi3ExitConfigurationMode() "the FMU has no structural parameter";
    fmi3GetNumberOfVariableDependencies(_vr: c_uint, _n: *mut usize) "providesPerElementDependencies=false";
    fmi3GetVariableDependencies(_vr: c_uint, _e: *mut usize, _i: *mut c_uint, _ei: *mut usize, _k: *mut i32, _n: usize)
        "providesPerElementDependencies=false";
    fmi3GetDirectionalDerivative(_u: *const c_uint, _nu: usize, _k: *const c_uint, _nk: usize, _s: *const f64,
        _ns: usize, _v: *mut f64, _nv: usize) "providesDirectionalDerivatives=false";
    fmi3GetAdjointDerivative(_u: *const c_uint, _nu: usize, _k: *const c_uint, _nk: usize, _s: *const f64,
        _ns: usize, _v: *mut f64, _nv: usize) "providesAdjointDerivatives=false";
    fmi3GetOutputDerivatives(_vr: *const c_uint, _n: usize, _o: *const i32, _v: *mut f64, _nv: usize)
        "maxOutputDerivativeOrder=0";
    fmi3GetClock(_vr: *const c_uint, _n: usize, _v: *mut bool) "the FMU has no clock";
    fmi3SetClock(_vr: *const c_uint, _n: usize, _v: *const bool) "the FMU has no clock";
    fmi3GetIntervalDecimal(_vr: *const c_uint, _n: usize, _i: *mut f64, _q: *mut i32) "the FMU has no clock";
    fmi3GetIntervalFraction(_vr: *const c_uint, _n: usize, _c: *mut u64, _r: *mut u64, _q: *mut i32)
        "the FMU has no clock";
    fmi3GetShiftDecimal(_vr: *const c_uint, _n: usize, _s: *mut f64) "the FMU has no clock";
    fmi3GetShiftFraction(_vr: *const c_uint, _n: usize, _c: *mut u64, _r: *mut u64) "the FMU has no clock";
    fmi3SetIntervalDecimal(_vr: *const c_uint, _n: usize, _i: *const f64) "the FMU has no clock";
    fmi3SetIntervalFraction(_vr: *const c_uint, _n: usize, _c: *const u64, _r: *const u64) "the FMU has no clock";
    fmi3SetShiftDecimal(_vr: *const c_uint, _n: usize, _s: *const f64) "the FMU has no clock";
    fmi3SetShiftFraction(_vr: *const c_uint, _n: usize, _c: *const u64, _r: *const u64) "the FMU has no clock";
    fmi3ActivateModelPartition(_clock: c_uint, _t: f64) "co-simulation only, no scheduled execution";
    fmi3EnterContinuousTimeMode() "co-simulation only, no model exchange";
    fmi3CompletedIntegratorStep(_no_set: bool, _event: *mut bool, _terminate: *mut bool)
        "co-simulation only, no model exchange";
    fmi3SetTime(_t: f64) "co-simulation only, no model exchange";
    fmi3SetContinuousStates(_x: *const f64, _n: usize) "co-simulation only, no model exchange";
    fmi3GetContinuousStateDerivatives(_dx: *mut f64, _n: usize) "co-simulation only, no model exchange";
    fmi3GetEventIndicators(_z: *mut f64, _n: usize) "co-simulation only, no model exchange";
    fmi3GetContinuousStates(_x: *mut f64, _n: usize) "co-simulation only, no model exchange";
    fmi3GetNominalsOfContinuousStates(_x: *mut f64, _n: usize) "co-simulation only, no model exchange";
    fmi3GetNumberOfEventIndicators(_n: *mut usize) "co-simulation only, no model exchange";
    fmi3GetNumberOfContinuousStates(_n: *mut usize) "co-simulation only, no model exchange";
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ERROR;

    #[test]
    fn null_instances_are_refused_not_dereferenced() {
        let (mut a, mut b, mut c, mut t) = (false, false, false, 0.0);
        // SAFETY: the out-pointers are valid; the instance is null.
        let s = unsafe { fmi3DoStep(std::ptr::null_mut(), 0.0, 1e-4, false, &mut a, &mut b, &mut c, &mut t) };
        assert_eq!(s, ERROR);
        assert_eq!(fmi3Terminate(std::ptr::null_mut()), ERROR);
        assert_eq!(fmi3EnterEventMode(std::ptr::null_mut()), ERROR);
        fmi3FreeInstance(std::ptr::null_mut());
        // SAFETY: null strings, no logger.
        assert!(unsafe {
            fmi3InstantiateModelExchange(
                std::ptr::null(),
                std::ptr::null(),
                std::ptr::null(),
                false,
                false,
                std::ptr::null_mut(),
                None,
            )
        }
        .is_null());
    }
}
