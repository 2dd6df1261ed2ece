//! GASOLINE/ChaNGa `.param` files: the line reader, GASOLINE's defaults
//! where they differ, the keys that do not map one to one (box, rungs,
//! `dDelta`, `dRedTo`, units, `bKDK`, ...) and the one warning listing the
//! keys benzine ignores. The mapping is documented in the
//! [parameters' module docs](super).

use std::collections::BTreeMap;
use std::path::Path;

// GASOLINE's own rounded cgs constants (master.c), kept in benzine-io
// beside the unit system they define, so that dGasConst derived from
// dMsolUnit and dKpcUnit is GASOLINE's to the last digit.
use benzine_io::units::{
    GASOLINE_GCGS, GASOLINE_KBOLTZ, GASOLINE_KPCCM, GASOLINE_MHYDR, GASOLINE_MSOLG,
};

use super::Params;
use super::error::{Location, ParamError};
use super::meta::{Kind, META, ParamMeta, Problem, Range, Raw, meta, uint_range_text};
use super::toml_file::resolve;
use super::validate::first_violation;

/// One `key = value` line.
#[derive(Debug)]
struct Entry {
    key: String,
    value: String,
    line: usize,
}

/// Keys read by dedicated code rather than through the table.
const GASOLINE_SPECIAL: &[&str] = &[
    "bPeriodic",
    "dPeriod",
    "dxPeriod",
    "dyPeriod",
    "dzPeriod",
    "iMaxRung",
    "dDelta",
    "dRedTo",
    "bKDK",
    "bStandard",
    "bCannonical",
    "dMsolUnit",
    "dKpcUnit",
    "iGasModel",
    "bGasAdiabatic",
    "bGasIsothermal",
    "bFastGas",
];

/// GASOLINE keys that change nothing benzine computes (verbosity, parallel
/// I/O, memory and speed knobs), with the value that makes them harmless
/// when only one does.
const GASOLINE_HARMLESS: &[(&str, Option<&str>)] = &[
    ("bVWarnings", None),
    ("bVDetails", None),
    ("bVStart", None),
    ("bVStep", None),
    ("bVRungStat", None),
    ("bOverwrite", None),
    ("bParaRead", None),
    ("bParaWrite", None),
    ("nIOProcessor", None),
    ("bLogTiming", None),
    ("bLogTimingStep", None),
    ("bLogTimingSubStep", None),
    ("bLogTimingStepTot", None),
    ("bLogTimingSubStepTot", None),
    ("dExtraStore", None),
    ("dExtraNodes", None),
    ("iCacheSize", None),
    ("nThreads", None),
    ("bDiag", None),
    ("dFracNoDomainDecomp", None),
    ("dFracNoDomainDimChoice", None),
    ("bDoDensity", Some("0")),
    ("bBulkViscosity", Some("0")),
    ("bGeometric", Some("0")),
    ("bRestart", Some("0")),
    ("bDoSinks", Some("0")),
    ("bStarForm", Some("0")),
    ("bFeedBack", Some("0")),
    // The limiter's type: 1 is Balsara's, the only one (bViscosityLimiter
    // turns it on and off).
    ("iViscosityLimiter", Some("1")),
];

/// Removes a `#` comment that is not inside double quotes.
fn strip_comment(line: &str) -> &str {
    let mut quoted = false;
    for (i, c) in line.char_indices() {
        match c {
            '"' => quoted = !quoted,
            '#' if !quoted => return &line[..i],
            _ => {}
        }
    }
    line
}

fn parse_param_lines(s: &str, origin: &str) -> Result<Vec<Entry>, ParamError> {
    let mut out = Vec::new();
    for (i, raw) in s.lines().enumerate() {
        let line = i + 1;
        let text = strip_comment(raw).trim();
        if text.is_empty() {
            continue;
        }
        let bad = |reason| ParamError::BadLine {
            at: Location::new(origin, Some(line)),
            text: raw.trim().to_string(),
            reason,
        };
        let Some((key, value)) = text.split_once('=') else {
            return Err(bad("expected `key = value`"));
        };
        let (key, value) = (key.trim(), value.trim());
        if key.is_empty() {
            return Err(bad("no key before `=`"));
        }
        if !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(bad("a key is made of letters, digits and `_`"));
        }
        if value.is_empty() {
            return Err(bad("no value after `=`"));
        }
        let value = if let Some(rest) = value.strip_prefix('"') {
            let Some(inner) = rest.strip_suffix('"') else {
                return Err(bad("a string opened with `\"` is not closed"));
            };
            if inner.contains('"') {
                return Err(bad("one quoted string per line"));
            }
            inner.to_string()
        } else {
            if value.split_whitespace().count() > 1 {
                return Err(bad("one value per line (quote a string with spaces)"));
            }
            value.to_string()
        };
        out.push(Entry {
            key: key.to_string(),
            value,
            line,
        });
    }
    Ok(out)
}

/// `dTheta (benzine gravity.theta)`: how `.param` errors name a key.
fn gasoline_key_text(g: &str, m: &ParamMeta) -> String {
    format!("{g} (benzine {})", m.toml_key())
}

/// Reads a GASOLINE value into the field of `m`.
fn apply_gasoline(
    m: &ParamMeta,
    p: &mut Params,
    e: &Entry,
    origin: &str,
) -> Result<(), ParamError> {
    let at = || Location::new(origin, Some(e.line));
    let key = || gasoline_key_text(&e.key, m);
    let wrong = |expected| ParamError::WrongType {
        at: at(),
        key: key(),
        expected,
        found: e.value.clone(),
    };
    let raw = match m.kind {
        Kind::Bool { .. } => Raw::Bool(
            e.value
                .parse::<i64>()
                .map_err(|_| wrong("an integer (0 off, 1 on)"))?
                != 0,
        ),
        Kind::Uint { .. } => Raw::Int(e.value.parse().map_err(|_| wrong("an integer"))?),
        Kind::Float { .. } | Kind::OptFloat { .. } | Kind::OptVec3 { .. } => {
            Raw::Float(e.value.parse().map_err(|_| wrong("a number"))?)
        }
        Kind::Path { .. } | Kind::OptPath { .. } | Kind::Choice { .. } => Raw::Str(e.value.clone()),
    };
    m.apply(p, &raw).map_err(|prob| match prob {
        Problem::WrongType(expected) => wrong(expected),
        Problem::OutOfRange(range) => ParamError::OutOfRange {
            at: at(),
            key: key(),
            value: e.value.clone(),
            range,
        },
    })
}

fn g_int(e: &Entry, origin: &str) -> Result<i64, ParamError> {
    e.value.parse().map_err(|_| ParamError::WrongType {
        at: Location::new(origin, Some(e.line)),
        key: e.key.clone(),
        expected: "an integer",
        found: e.value.clone(),
    })
}

fn g_positive(e: &Entry, origin: &str) -> Result<f64, ParamError> {
    let at = Location::new(origin, Some(e.line));
    let x: f64 = e.value.parse().map_err(|_| ParamError::WrongType {
        at: at.clone(),
        key: e.key.clone(),
        expected: "a number",
        found: e.value.clone(),
    })?;
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(ParamError::OutOfRange {
            at,
            key: e.key.clone(),
            value: e.value.clone(),
            range: Range::above(0.0).text(),
        })
    }
}

pub(super) fn parse_gasoline(
    s: &str,
    origin: &str,
    base: Option<&Path>,
) -> Result<(Params, Vec<String>), ParamError> {
    let entries = parse_param_lines(s, origin)?;
    let mut warnings = Vec::new();
    // Last value wins, as when GASOLINE reads the file line by line.
    let mut by_key: BTreeMap<&str, &Entry> = BTreeMap::new();
    for e in &entries {
        if let Some(first) = by_key.insert(&e.key, e) {
            warnings.push(format!(
                "{origin}:{}: {} given again (before on line {}): the last value wins, \
                 as in GASOLINE",
                e.line, e.key, first.line
            ));
        }
    }
    let get = |k: &str| by_key.get(k).copied();
    let mut in_order: Vec<&Entry> = by_key.values().copied().collect();
    in_order.sort_by_key(|e| e.line);

    let mut p = Params::default();
    // GASOLINE's defaults where they differ from benzine's.
    for m in META {
        if let (Some(g), Some(d)) = (m.gasoline, m.gasoline_default)
            && get(g).is_none()
        {
            let e = Entry {
                key: g.to_string(),
                value: d.to_string(),
                line: 0,
            };
            apply_gasoline(m, &mut p, &e, "GASOLINE's defaults")?;
        }
    }

    let mut unimplemented = Vec::new();
    let mut no_effect = Vec::new();
    let mut harmless = Vec::new();
    for e in &in_order {
        let key = e.key.as_str();
        if GASOLINE_SPECIAL.contains(&key) {
            continue;
        }
        if let Some(m) = META.iter().find(|m| m.gasoline == Some(key)) {
            apply_gasoline(m, &mut p, e, origin)?;
        } else if GASOLINE_HARMLESS
            .iter()
            .any(|(k, v)| *k == key && v.is_none_or(|v| v == e.value))
        {
            harmless.push(key.to_string());
        } else {
            let known = META
                .iter()
                .filter_map(|m| m.gasoline)
                .chain(GASOLINE_SPECIAL.iter().copied())
                .find(|k| k.eq_ignore_ascii_case(key));
            unimplemented.push(match known {
                Some(k) => format!(
                    "{key} = {} (line {}; did you mean {k}? keys are case-sensitive)",
                    e.value, e.line
                ),
                None => format!("{key} = {} (line {})", e.value, e.line),
            });
        }
    }

    // bPeriodic with the box sides.
    let periodic = match get("bPeriodic") {
        Some(e) => g_int(e, origin)? != 0,
        None => false,
    };
    let side_keys = ["dxPeriod", "dyPeriod", "dzPeriod"];
    if periodic {
        let side = |e: &Entry| -> Result<f64, ParamError> {
            if e.value.parse::<f64>() == Ok(0.0) {
                return Err(ParamError::Invalid {
                    at: Location::new(origin, Some(e.line)),
                    key: e.key.clone(),
                    message: "0 (no period along an axis) is not supported: benzine's \
                              periodic boxes are cubic only"
                        .to_string(),
                });
            }
            g_positive(e, origin)
        };
        let d = match get("dPeriod") {
            Some(e) => side(e)?,
            None => 1.0,
        };
        let mut l = [d; 3];
        for (k, key) in side_keys.iter().enumerate() {
            if let Some(e) = get(key) {
                l[k] = side(e)?;
            }
        }
        if l[0] == l[1] && l[1] == l[2] {
            p.gravity.periodic = Some(l[0]);
        } else if p.gravity.enabled {
            let line = side_keys
                .iter()
                .chain(["dPeriod"].iter())
                .filter_map(|k| get(k))
                .map(|e| e.line)
                .min();
            return Err(ParamError::Invalid {
                at: Location::new(origin, line),
                key: "dxPeriod, dyPeriod, dzPeriod".to_string(),
                message: format!(
                    "the periodic box {} x {} x {} is not a cube: benzine's periodic \
                     gravity supports cubic boxes only (a gas-only run, bDoGravity = 0, \
                     may keep it for SPH)",
                    l[0], l[1], l[2]
                ),
            });
        } else {
            p.gas.periodic_box = Some(l);
        }
        if get("nReplicas").is_none() {
            p.gravity.n_replicas = 1; // GASOLINE's default with bPeriodic
        }
    } else {
        for key in ["dPeriod", "dxPeriod", "dyPeriod", "dzPeriod"] {
            if get(key).is_some() {
                no_effect.push(format!("{key} (bPeriodic = 0)"));
            }
        }
    }

    // GASOLINE's rungs are 0..iMaxRung, its default iMaxRung = 1.
    p.run.max_rung = 0;
    if let Some(e) = get("iMaxRung") {
        let i = g_int(e, origin)?;
        if i > 31 {
            return Err(ParamError::OutOfRange {
                at: Location::new(origin, Some(e.line)),
                key: "iMaxRung (benzine run.max_rung = iMaxRung - 1)".to_string(),
                value: e.value.clone(),
                range: uint_range_text(1, 31),
            });
        }
        if i < 1 {
            warnings.push(format!(
                "{origin}:{}: iMaxRung = {i} taken as 1 (a single rung), as GASOLINE does",
                e.line
            ));
        }
        p.run.max_rung = (i.max(1) - 1) as u8;
    }

    if let Some(e) = get("dRedTo") {
        if p.cosmology.comoving {
            let m = meta("cosmology", "redshift_final").unwrap_or(&META[0]);
            apply_gasoline(m, &mut p, e, origin)?;
        } else {
            no_effect.push("dRedTo (bComove = 0)".to_string());
        }
    }

    let derived_step = p.cosmology.comoving && p.cosmology.redshift_final.is_some();
    let dt_meta = meta("run", "dt").unwrap_or(&META[0]);
    match get("dDelta") {
        Some(e) if e.value.parse::<f64>() == Ok(0.0) => {
            if p.run.n_steps == 0 || derived_step {
                no_effect.push("dDelta = 0 (nSteps = 0: no step is taken)".to_string());
            } else {
                return Err(ParamError::Invalid {
                    at: Location::new(origin, Some(e.line)),
                    key: gasoline_key_text("dDelta", dt_meta),
                    message: format!(
                        "is 0, but nSteps = {} steps need a base time step > 0",
                        p.run.n_steps
                    ),
                });
            }
        }
        Some(e) => apply_gasoline(dt_meta, &mut p, e, origin)?,
        None => {
            if p.run.n_steps > 0 && !derived_step {
                return Err(ParamError::Invalid {
                    at: Location::new(origin, get("nSteps").map(|e| e.line)),
                    key: gasoline_key_text("dDelta", dt_meta),
                    message: format!(
                        "missing: nSteps = {} steps need a base time step dDelta > 0 \
                         (or bComove = 1 with dRedTo)",
                        p.run.n_steps
                    ),
                });
            }
        }
    }

    if let Some(e) = get("bKDK")
        && g_int(e, origin)? == 0
    {
        return Err(ParamError::Invalid {
            at: Location::new(origin, Some(e.line)),
            key: "bKDK".to_string(),
            message: "0 (drift-kick-drift) is not supported: benzine integrates with \
                      kick-drift-kick only (set bKDK = 1 or remove the line)"
                .to_string(),
        });
    }
    if let Some(e) = get("bStandard")
        && g_int(e, origin)? == 0
    {
        warnings.push(format!(
            "{origin}:{}: bStandard = 0: GASOLINE would write native-endian Tipsy; \
                 benzine reads standard and native-endian Tipsy alike and writes standard \
                 (big-endian) Tipsy",
            e.line
        ));
    }
    if let Some(e) = get("bCannonical")
        && g_int(e, origin)? == 0
    {
        if p.cosmology.comoving {
            return Err(ParamError::Invalid {
                at: Location::new(origin, Some(e.line)),
                key: "bCannonical".to_string(),
                message: "0 is not supported in comoving runs: benzine integrates the \
                          canonical momentum p = a^2 dx/dt (set bCannonical = 1)"
                    .to_string(),
            });
        }
        warnings.push(format!(
            "{origin}:{}: bCannonical = 0 reset to 1, as GASOLINE does for bComove = 0",
            e.line
        ));
    }
    match (get("dMsolUnit"), get("dKpcUnit")) {
        (Some(em), Some(ek)) => {
            let (msol, kpc) = (g_positive(em, origin)?, g_positive(ek, origin)?);
            p.run.mass_unit_msun = Some(msol);
            p.run.length_unit_kpc = Some(kpc);
            p.gas.gas_const = kpc * GASOLINE_KPCCM * GASOLINE_KBOLTZ
                / GASOLINE_MHYDR
                / GASOLINE_GCGS
                / msol
                / GASOLINE_MSOLG;
            let overridden = match get("dGasConst") {
                Some(e) => format!(", replacing dGasConst = {} as GASOLINE does", e.value),
                None => String::new(),
            };
            warnings.push(format!(
                "{origin}:{}: dMsolUnit and dKpcUnit set the gas constant to {} code units \
                 (G = 1){overridden}, and the unit system of HDF5 snapshots and GADGET \
                 initial conditions",
                em.line.min(ek.line),
                p.gas.gas_const
            ));
        }
        (Some(e), None) | (None, Some(e)) => {
            g_positive(e, origin)?;
            warnings.push(format!(
                "{origin}:{}: {} ignored: GASOLINE uses dMsolUnit only together with \
                 dKpcUnit",
                e.line, e.key
            ));
        }
        (None, None) => {}
    }

    // The gas model: iGasModel, or GASOLINE's older switches.
    let model_meta = meta("gas", "model").unwrap_or(&META[0]);
    for (key, model) in [
        ("bGasAdiabatic", "adiabatic"),
        ("bGasIsothermal", "isothermal"),
    ] {
        if let Some(e) = get(key)
            && g_int(e, origin)? != 0
        {
            model_meta
                .apply(&mut p, &Raw::Str(model.to_string()))
                .map_err(|_| ParamError::Invalid {
                    at: Location::new(origin, Some(e.line)),
                    key: key.to_string(),
                    message: "cannot set the gas model".to_string(),
                })?;
        }
    }
    if let Some(e) = get("iGasModel") {
        let model = match g_int(e, origin)? {
            0 => "adiabatic",
            1 => "isothermal",
            2 => {
                p.gas.cooling = true;
                "adiabatic"
            }
            _ => {
                return Err(ParamError::OutOfRange {
                    at: Location::new(origin, Some(e.line)),
                    key: gasoline_key_text("iGasModel", model_meta),
                    value: e.value.clone(),
                    range: "0 (adiabatic), 1 (isothermal) or 2 (cooling)".to_string(),
                });
            }
        };
        let _ = model_meta.apply(&mut p, &Raw::Str(model.to_string()));
    }

    if let Some(e) = get("bFastGas")
        && g_int(e, origin)? == 0
    {
        p.gas.fast_gas = 0.0;
    }

    // GASOLINE's bDoGas defaults to on: its problems run unchanged, and a
    // file without gas particles does no SPH either way.
    if get("bDoGas").is_none() {
        p.gas.enabled = true;
    }

    if let Some(v) = first_violation(&p) {
        let m = v.meta();
        let (line, key) = match m.gasoline {
            Some(g) => (get(g).map(|e| e.line), gasoline_key_text(g, m)),
            None => (None, m.toml_key()),
        };
        return Err(v.into_error(Location::new(origin, line), key));
    }
    if let Some(base) = base {
        if get("achInFile").is_some() {
            p.run.input = p.run.input.map(|i| resolve(base, &i));
        }
        if get("achOutName").is_some() {
            p.run.output = resolve(base, &p.run.output);
        }
    }

    let mut parts = Vec::new();
    if !unimplemented.is_empty() {
        parts.push(format!(
            "not implemented by benzine: {}",
            unimplemented.join(", ")
        ));
    }
    if !no_effect.is_empty() {
        parts.push(format!("without effect here: {}", no_effect.join(", ")));
    }
    if !harmless.is_empty() {
        parts.push(format!("harmless: {}", harmless.join(", ")));
    }
    if !parts.is_empty() {
        warnings.insert(
            0,
            format!(
                "{origin}: GASOLINE parameters ignored ({})",
                parts.join("; ")
            ),
        );
    }
    Ok((p, warnings))
}
