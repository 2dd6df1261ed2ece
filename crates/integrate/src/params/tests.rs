use super::meta::{META, NO_SOFT, edit_distance};
use super::*;

fn toml_err(s: &str) -> ParamError {
    match Params::from_toml_str(s, "t.toml") {
        Ok(_) => panic!("expected an error for {s:?}"),
        Err(e) => e,
    }
}

fn param_ok(s: &str) -> (Params, Vec<String>) {
    Params::from_gasoline_str(s, "t.param").unwrap_or_else(|e| panic!("{s:?}: {e}"))
}

fn param_err(s: &str) -> ParamError {
    match Params::from_gasoline_str(s, "t.param") {
        Ok(_) => panic!("expected an error for {s:?}"),
        Err(e) => e,
    }
}

fn line(e: &ParamError) -> Option<usize> {
    e.location().and_then(|l| l.line)
}

#[test]
fn empty_or_comment_only_file_gives_the_defaults() {
    for s in ["", "\n\n", "# nothing here\n", "[run]\n[gas]\n"] {
        let (p, w) = Params::from_toml_str(s, "t.toml").unwrap();
        assert_eq!(p, Params::default(), "{s:?}");
        assert!(w.is_empty());
    }
    Params::default().validate().unwrap();
}

#[test]
fn values_are_read_into_their_fields() {
    let s = "[run]\nn_steps = 10\ndt = 0.5\nmax_rung = 3\ninput = \"ic.std\"\n\
             [gravity]\ntheta = 0.5\norder = 2\nperiodic = 2\nsoftening = 0.01\n\
             [cosmology]\ncomoving = true\nhubble0 = 2.894405\nredshift_final = 0\n\
             [gas]\nenabled = true\ngamma = 1.4\n";
    let (p, _) = Params::from_toml_str(s, "t.toml").unwrap();
    assert_eq!(p.run.n_steps, 10);
    assert_eq!(p.run.dt, 0.5);
    assert_eq!(p.run.max_rung, 3);
    assert_eq!(p.run.input.as_deref(), Some(Path::new("ic.std")));
    assert_eq!(p.gravity.theta, 0.5);
    assert_eq!(p.gravity.order, 2);
    // An integer is accepted for a real value.
    assert_eq!(p.gravity.periodic, Some(2.0));
    assert_eq!(p.gravity.softening, Some(0.01));
    assert!(p.cosmology.comoving);
    assert_eq!(p.cosmology.redshift_final, Some(0.0));
    assert!(p.gas.enabled);
    assert_eq!(p.gas.gamma, 1.4);
    // Dotted keys and inline tables are the same TOML.
    let (q, _) =
        Params::from_toml_str("gravity.theta = 0.5\nrun = { n_steps = 10 }\n", "t").unwrap();
    assert_eq!((q.gravity.theta, q.run.n_steps), (0.5, 10));
}

#[test]
fn unknown_key_names_the_key_line_and_closest_valid_key() {
    let e = toml_err("[gravity]\ntheta = 0.7\nthetta = 0.5\n");
    match &e {
        ParamError::UnknownKey {
            key, suggestion, ..
        } => {
            assert_eq!(key, "gravity.thetta");
            assert_eq!(suggestion.as_deref(), Some("gravity.theta"));
        }
        other => panic!("{other}"),
    }
    assert_eq!(line(&e), Some(3));
    let msg = e.to_string();
    assert!(msg.starts_with("t.toml:3:"), "{msg}");
    assert!(msg.contains("did you mean gravity.theta?"), "{msg}");

    // Other typos, a key in the wrong table, a GASOLINE name in TOML, a
    // key outside any table.
    let cases = [
        ("[run]\nnsteps = 3\n", "run.nsteps", Some("run.n_steps")),
        ("[gas]\ngama = 1.4\n", "gas.gama", Some("gas.gamma")),
        ("[run]\ntheta = 0.5\n", "run.theta", Some("gravity.theta")),
        ("theta = 0.5\n", "theta", Some("gravity.theta")),
        ("[gravity]\nfoo_bar_baz = 1\n", "gravity.foo_bar_baz", None),
    ];
    for (s, want_key, want) in cases {
        match toml_err(s) {
            ParamError::UnknownKey {
                key, suggestion, ..
            } => {
                assert_eq!(key, want_key, "{s:?}");
                assert_eq!(suggestion.as_deref(), want, "{s:?}");
            }
            other => panic!("{s:?}: {other}"),
        }
    }
    match toml_err("[gravity]\ndTheta = 0.5\n") {
        ParamError::UnknownKey { suggestion, .. } => {
            let s = suggestion.unwrap();
            assert!(s.starts_with("gravity.theta"), "{s}");
            assert!(s.contains("GASOLINE"), "{s}");
        }
        other => panic!("{other}"),
    }
}

#[test]
fn unknown_table_is_an_error_with_a_suggestion() {
    let e = toml_err("[run]\nn_steps = 1\n[gravitty]\ntheta = 0.5\n");
    match &e {
        ParamError::UnknownTable {
            table, suggestion, ..
        } => {
            assert_eq!(table, "gravitty");
            assert_eq!(suggestion.as_deref(), Some("[gravity]"));
        }
        other => panic!("{other}"),
    }
    assert_eq!(line(&e), Some(3));
    assert!(e.to_string().contains("did you mean [gravity]?"), "{e}");
    // An empty unknown table is reported too, and a far-off name gets
    // no suggestion.
    match toml_err("[output]\n") {
        ParamError::UnknownTable {
            table, suggestion, ..
        } => {
            assert_eq!(table, "output");
            assert_eq!(suggestion, None);
        }
        other => panic!("{other}"),
    }
}

#[test]
fn wrong_types_name_key_value_and_expected_type() {
    let cases = [
        (
            "[gravity]\ntheta = \"big\"\n",
            "gravity.theta",
            "\"big\"",
            "a number",
        ),
        (
            "[gravity]\norder = 2.5\n",
            "gravity.order",
            "2.5",
            "an integer",
        ),
        (
            "[gravity]\nenabled = 1\n",
            "gravity.enabled",
            "1",
            "true or false",
        ),
        (
            "[gravity]\nperiodic = \"1\"\n",
            "gravity.periodic",
            "\"1\"",
            "a number",
        ),
        (
            "[run]\ninput = 3\n",
            "run.input",
            "3",
            "a path (a quoted string)",
        ),
        (
            "[run]\nn_steps = 1979-05-27\n",
            "run.n_steps",
            "1979-05-27",
            "an integer",
        ),
        (
            "[gas]\nperiodic_box = [1.0, 2.0]\n",
            "gas.periodic_box",
            "[1.0, 2.0]",
            "an array of 3 numbers",
        ),
        (
            "[gravity]\nsoftening = { a = 1 }\n",
            "gravity.softening",
            "{ a = 1 }",
            "a number",
        ),
        ("gravity = 3\n", "gravity", "3", "a table"),
        (
            "[[run]]\nn_steps = 1\n",
            "run",
            "[{ n_steps = 1 }]",
            "a table",
        ),
    ];
    for (s, want_key, want_found, want_expected) in cases {
        let e = toml_err(s);
        match &e {
            ParamError::WrongType {
                key,
                expected,
                found,
                ..
            } => {
                assert_eq!(key, want_key, "{s:?}");
                assert_eq!(*expected, want_expected, "{s:?}");
                assert_eq!(found, want_found, "{s:?}");
            }
            other => panic!("{s:?}: {other}"),
        }
        assert!(e.to_string().contains(want_key), "{e}");
    }
}

#[test]
fn out_of_range_values_name_key_value_and_range() {
    let cases = [
        ("gravity", "theta", "2.0", "a number in (0, 1.5]"),
        ("gravity", "theta", "0.0", "a number in (0, 1.5]"),
        ("gravity", "theta", "nan", "a number in (0, 1.5]"),
        ("gravity", "order", "7", "an integer from 1 to 6"),
        ("gravity", "order", "0", "an integer from 1 to 6"),
        ("run", "max_rung", "31", "an integer from 0 to 30"),
        ("run", "eta", "-1.0", "a finite number > 0"),
        ("run", "dt", "0.0", "a finite number > 0"),
        ("run", "dt", "inf", "a finite number > 0"),
        ("run", "n_steps", "-1", "an integer >= 0"),
        ("run", "ranks", "0", "an integer from 1 to 65536"),
        ("run", "output", "\"\"", "a non-empty path"),
        ("gravity", "n_bucket", "0", "an integer from 1 to 256"),
        ("gravity", "n_bucket", "257", "an integer from 1 to 256"),
        ("gravity", "n_group", "0", "an integer from 1 to 4096"),
        ("gravity", "n_group", "4097", "an integer from 1 to 4096"),
        ("gravity", "n_replicas", "6", "an integer from 0 to 5"),
        (
            "gravity",
            "precision",
            "\"single\"",
            "one of \"double\", \"mixed\"",
        ),
        ("gravity", "softening", "-0.01", "a finite number >= 0"),
        ("gravity", "periodic", "0", "a finite number > 0"),
        ("gravity", "g", "0", "a finite number > 0"),
        ("cosmology", "omega_matter", "-0.1", "a finite number >= 0"),
        ("cosmology", "omega_lambda", "-0.7", "a finite number >= 0"),
        (
            "cosmology",
            "omega_radiation",
            "-1e-5",
            "a finite number >= 0",
        ),
        ("cosmology", "hubble0", "-1", "a finite number >= 0"),
        ("gas", "gamma", "1.0", "a finite number > 1"),
        ("gas", "n_smooth", "1", "an integer from 2 to 65536"),
        ("gas", "eta_courant", "0", "a finite number > 0"),
        ("analysis", "fof_b", "0", "a finite number > 0"),
        ("analysis", "pk_grid", "1025", "an integer from 0 to 1024"),
        (
            "gas",
            "periodic_box",
            "[1.0, -2.0, 1.0]",
            "3 numbers, each a finite number > 0",
        ),
    ];
    for (table, key, value, range) in cases {
        let s = format!("# header\n[{table}]\n{key} = {value}\n");
        let e = toml_err(&s);
        match &e {
            ParamError::OutOfRange {
                key: k,
                value: v,
                range: r,
                ..
            } => {
                assert_eq!(k, &format!("{table}.{key}"), "{s}");
                assert_eq!(v, value, "{s}");
                assert_eq!(r, range, "{s}");
            }
            other => panic!("{s}: {other}"),
        }
        assert_eq!(line(&e), Some(3), "{s}");
        let msg = e.to_string();
        assert!(msg.contains(value) && msg.contains(range), "{msg}");
    }
    // The ends of the closed ranges are valid.
    let s = "[run]\nmax_rung = 30\n[gravity]\ntheta = 1.5\norder = 1\nn_bucket = 256\n\
             n_replicas = 5\nsoftening = 0\n[gas]\nn_smooth = 2\ngamma = 1.0001\n";
    Params::from_toml_str(s, "t.toml").unwrap();
}

#[test]
fn rules_between_values_are_checked() {
    let cases = [
        (
            "[run]\ngrav_step = true\n[gravity]\nenabled = false\n",
            "run.grav_step",
            Some(2),
            "gravity walk",
        ),
        (
            "[cosmology]\ncomoving = true\n",
            "cosmology.hubble0",
            None,
            "Hubble constant > 0",
        ),
        (
            "[cosmology]\nhubble0 = 1\nredshift_final = 0\n",
            "cosmology.redshift_final",
            Some(3),
            "comoving = true",
        ),
        (
            "[gas]\nperiodic_box = [30, 2, 2]\n",
            "gas.periodic_box",
            Some(2),
            "cubic boxes only",
        ),
        (
            "[gravity]\nenabled = false\nperiodic = 1\n[gas]\nperiodic_box = [30, 2, 2]\n",
            "gas.periodic_box",
            Some(5),
            "not both",
        ),
        (
            "[analysis]\nenabled = true\n",
            "analysis.enabled",
            Some(2),
            "periodic box",
        ),
    ];
    for (s, want_key, want_line, want_text) in cases {
        let e = toml_err(s);
        match &e {
            ParamError::Invalid { key, message, .. } => {
                assert_eq!(key, want_key, "{s:?}");
                assert!(message.contains(want_text), "{s:?}: {message}");
            }
            other => panic!("{s:?}: {other}"),
        }
        assert_eq!(line(&e), want_line, "{s:?}");
    }
    // A gas-only run may have a non-cubic box.
    let (p, _) = Params::from_toml_str(
        "[gravity]\nenabled = false\n[gas]\nperiodic_box = [30, 2, 2]\n",
        "t",
    )
    .unwrap();
    assert_eq!(p.gas.periodic_box, Some([30.0, 2.0, 2.0]));
    // validate() catches the same in parameters built in code.
    let mut p = Params::default();
    p.gravity.theta = 2.0;
    match p.validate() {
        Err(ParamError::OutOfRange { key, .. }) => assert_eq!(key, "gravity.theta"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn toml_syntax_errors_carry_the_line() {
    let e = toml_err("[gravity]\ntheta = 0.7\norder = \n");
    assert!(matches!(e, ParamError::Syntax { .. }), "{e}");
    assert_eq!(line(&e), Some(3));
    assert!(e.to_string().starts_with("t.toml:3: not valid TOML"), "{e}");
    let e = toml_err("[gravity]\ntheta = 0.7\ntheta = 0.8\n");
    assert!(matches!(e, ParamError::Syntax { .. }), "{e}");
    assert_eq!(line(&e), Some(3));
}

/// Two parameter sets that between them change every field from its
/// default (one has a cubic periodic box, the other a non-cubic one,
/// which needs gravity off), with awkward floats and paths.
fn everything_changed() -> [Params; 2] {
    let mut a = Params::default();
    a.run.input = Some(PathBuf::from("/data/ic \"quoted\" \\ ünï.std"));
    a.run.output = PathBuf::from("out/run#1");
    a.run.n_steps = 123_456_789_012;
    a.run.dt = 0.1 + 0.2;
    a.run.max_rung = 30;
    a.run.eta = 1e-300;
    a.run.eps_acc_step = false;
    a.run.grav_step = true;
    a.run.density_step = true;
    a.run.output_interval = 7;
    a.run.log_interval = 0;
    a.run.checkpoint_interval = 100;
    a.run.threads = 3;
    a.run.ranks = 4;
    a.run.snapshot_format = super::SnapshotFormat::Hdf5;
    a.run.snapshot_files = super::SnapshotFiles::PerRank;
    a.run.hdf5_compression = 9;
    a.run.mass_unit_msun = Some(2.325e5);
    a.run.length_unit_kpc = Some(1.0 / 3.0);
    a.gravity.theta = 1.0 / 3.0;
    a.gravity.theta2 = Some(1.5);
    a.gravity.a_switch_theta = 0.1 + 0.2;
    a.gravity.rel_tol = Some(1e-300);
    a.gravity.order = 1;
    a.gravity.softening = Some(0.0);
    a.gravity.g = 4.300917270e-6;
    a.gravity.n_bucket = 256;
    a.gravity.n_group = 4096;
    a.gravity.periodic = Some(1e20);
    a.gravity.n_replicas = 5;
    a.gravity.precision = benzine_tree::gravity::Precision::Double;
    a.cosmology.comoving = true;
    a.cosmology.hubble0 = 2.894405;
    a.cosmology.omega_matter = 0.3089;
    a.cosmology.omega_lambda = 0.6911;
    a.cosmology.omega_radiation = 8.4e-5;
    a.cosmology.redshift_final = Some(-0.5);
    a.gas.enabled = true;
    a.gas.n_smooth = 48;
    a.gas.eta_courant = 0.2;
    a.gas.kernel = benzine_sph::Kernel::WendlandC4;
    a.gas.model = benzine_sph::GasModel::Isothermal;
    a.gas.density_form = benzine_sph::DensityForm::Gather;
    a.gas.force_form = benzine_sph::ForceForm::Geometric;
    a.gas.viscosity = benzine_sph::Viscosity::SignalVelocity;
    a.gas.viscosity_limiter = false;
    a.gas.h_min_over_soft = 0.25;
    a.gas.step_limiter = 0.0;
    a.gas.fast_gas = 0.3;
    a.gas.analytic_hubble_cooling = true;
    a.gas.thermal_diffusion = 0.03;
    a.gas.thermal_diffusion_form = benzine_sph::DiffusionForm::VelocityDifference;
    a.gas.metal_diffusion = 0.05;
    a.gas.eta_diffusion = 0.25;
    a.gas.alpha = 0.0;
    a.gas.beta = 0.0;
    a.gas.gamma = 1.4;
    a.gas.gas_const = 0.66667;
    a.gas.mean_molecular_weight = 0.59;
    a.analysis.enabled = true;
    a.analysis.fof_b = 0.168;
    a.analysis.min_members = 32;
    a.analysis.pk_grid = 0;
    a.analysis.power_interlace = false;
    a.analysis.image_pixels = 8192;
    let mut b = a.clone();
    // Cooling needs the adiabatic model (and the units `a` has).
    b.gas.model = benzine_sph::GasModel::Adiabatic;
    b.gas.cooling = true;
    b.gas.uv_background = false;
    b.gas.uv_table = benzine_sph::cooling::UvBackground::FaucherGiguere2011;
    b.gas.temperature_floor = 1e4;
    b.gas.ion_output = true;
    // Metals with FG2011 are refused only with the background on.
    b.gas.metal_cooling = true;
    b.gas.non_equilibrium = true;
    b.run.grav_step = false;
    b.gravity.enabled = false;
    b.gravity.periodic = None;
    // The cell-cell walk: open boundaries, one rank, no relative criterion.
    b.gravity.walk = benzine_tree::gravity::Walk::CellCell;
    b.gravity.rel_tol = Some(0.0);
    b.run.ranks = 1;
    b.analysis.enabled = false;
    b.gas.periodic_box = Some([30.0, 2.0, f64::MIN_POSITIVE]);
    [a, b]
}

#[test]
fn to_toml_string_round_trips() {
    let d = Params::default();
    let (back, _) = Params::from_toml_str(&d.to_toml_string(), "default").unwrap();
    assert_eq!(back, d);

    let sets = everything_changed();
    // The test covers every parameter of the table...
    for m in META {
        assert!(
            sets.iter().any(|p| m.value_toml(p) != m.value_toml(&d)),
            "{} is not changed by the round-trip test",
            m.toml_key()
        );
    }
    for p in &sets {
        p.validate().unwrap();
        let text = p.to_toml_string();
        let (back, w) = Params::from_toml_str(&text, "round trip").unwrap();
        // ...and whole-struct equality catches a field the table lacks.
        assert_eq!(&back, p, "{text}");
        assert!(w.is_empty());
        // Writing again gives the same text.
        assert_eq!(back.to_toml_string(), text);
    }
}

#[test]
fn explain_lists_every_parameter_with_unit_and_default_under_its_table() {
    let text = Params::explain();
    let header = |t: &str| {
        text.find(&format!("\n[{t}]\n"))
            .unwrap_or_else(|| panic!("no [{t}] in\n{text}"))
    };
    let starts: Vec<usize> = TABLES.iter().map(|t| header(t)).collect();
    assert!(
        starts.windows(2).all(|w| w[0] < w[1]),
        "tables out of order"
    );
    assert_eq!(metadata().len(), META.len());
    for m in META {
        let entry = format!("\n  {} = {}\n", m.name, m.default_text());
        let t = TABLES.iter().position(|&t| t == m.table).unwrap();
        // Searched from its table's header: names repeat across tables
        // (gas.enabled, analysis.enabled).
        let at = text[starts[t]..]
            .find(&entry)
            .map(|i| i + starts[t])
            .unwrap_or_else(|| panic!("{} missing: {entry:?}", m.toml_key()));
        assert!(at > starts[t], "{} outside its table", m.toml_key());
        if t + 1 < TABLES.len() {
            assert!(at < starts[t + 1], "{} outside its table", m.toml_key());
        }
        // The entry's own lines: it, then those indented under it.
        let mut lines = text[at + 1..].lines();
        let first = lines.next().unwrap_or("");
        let block: Vec<&str> = std::iter::once(first)
            .chain(lines.take_while(|l| l.starts_with("      ")))
            .collect();
        let block = block.join("\n");
        assert!(block.contains(&format!("unit: {}", m.unit)), "{block}");
        assert!(block.contains(&m.range()), "{block}");
        if let Some(g) = m.gasoline {
            assert!(block.contains(&format!("GASOLINE: {g}")), "{block}");
        }
    }
    // The defaults come from Params::default(), not a copy.
    assert!(text.contains("\n  theta = 0.7\n"));
    assert!(text.contains("\n  gamma = 1.6666666666666667\n"));
    assert!(text.contains(&format!("\n  softening = none ({NO_SOFT})\n")));
    assert!(text.contains("\n  output = \"benzine\"\n"));
}

#[test]
fn edit_distance_is_levenshtein() {
    // Hand-counted distances.
    assert_eq!(edit_distance("", ""), 0);
    assert_eq!(edit_distance("theta", "theta"), 0);
    assert_eq!(edit_distance("thetta", "theta"), 1);
    assert_eq!(edit_distance("kitten", "sitting"), 3);
    assert_eq!(edit_distance("", "abc"), 3);
    assert_eq!(edit_distance("gravity", "gravitty"), 1);
}

// ---- GASOLINE .param

#[test]
fn gasoline_keys_map_to_fields() {
    let s = "# a comment\n\
             dTheta = 0.55   # trailing comment\n\
             iOrder = 2\n\
             bPeriodic = 1\n\
             dPeriod = 2.5\n\
             nReplicas = 2\n\
             dSoft = 0.01\n\
             nSteps = 40\n\
             dDelta = 0.125\n\
             iMaxRung = 10\n\
             dEta = 0.2\n\
             bEpsAccStep = 0\n\
             bGravStep = 1\n\
             bDensityStep = 1\n\
             bKDK = 1\n\
             bComove = 1\n\
             dHubble0 = 2.894405\n\
             dOmega0 = 0.3\n\
             dLambda = 0.7\n\
             dOmegaRad = 1e-4\n\
             achInFile = \"ics/run #3.std\"\n\
             achOutName = out\n\
             iOutInterval = 5\n\
             iLogInterval = 2\n\
             iCheckInterval = 0\n\
             bDoGravity = 1\n\
             bDoGas = 0\n\
             nSmooth = 48\n\
             dEtaCourant = 0.3\n\
             dConstAlpha = 0.5\n\
             dConstBeta = 1\n\
             dConstGamma = 1.4\n\
             dGasConst = 0.4\n\
             dMeanMolWeight = 0.59\n\
             nBucket = 16\n\
             bStandard = 1\n\
             bCannonical = 1\n";
    let (p, w) = param_ok(s);
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(p.gravity.theta, 0.55);
    assert_eq!(p.gravity.order, 2);
    assert_eq!(p.gravity.periodic, Some(2.5));
    assert_eq!(p.gravity.n_replicas, 2);
    assert_eq!(p.gravity.softening, Some(0.01));
    assert_eq!(p.run.n_steps, 40);
    assert_eq!(p.run.dt, 0.125);
    assert_eq!(p.run.max_rung, 9, "iMaxRung counts rungs 0..iMaxRung");
    assert_eq!(p.run.eta, 0.2);
    assert!(!p.run.eps_acc_step && p.run.grav_step && p.run.density_step);
    assert!(p.cosmology.comoving);
    assert_eq!(p.cosmology.hubble0, 2.894405);
    assert_eq!(p.cosmology.omega_matter, 0.3);
    assert_eq!(p.cosmology.omega_lambda, 0.7);
    assert_eq!(p.cosmology.omega_radiation, 1e-4);
    assert_eq!(p.cosmology.redshift_final, None);
    assert_eq!(p.run.input.as_deref(), Some(Path::new("ics/run #3.std")));
    assert_eq!(p.run.output, Path::new("out"));
    assert_eq!(p.run.output_interval, 5);
    assert_eq!(p.run.log_interval, 2);
    assert_eq!(p.run.checkpoint_interval, 0);
    assert!(p.gravity.enabled && !p.gas.enabled);
    assert_eq!(p.gas.n_smooth, 48);
    assert_eq!(p.gas.eta_courant, 0.3);
    assert_eq!((p.gas.alpha, p.gas.beta, p.gas.gamma), (0.5, 1.0, 1.4));
    assert_eq!((p.gas.gas_const, p.gas.mean_molecular_weight), (0.4, 0.59));
    assert_eq!(p.gravity.n_bucket, 16);
}

#[test]
fn diffusion_parameters_map_from_gasoline_and_refuse_negative_coefficients() {
    let s = "dThermalDiffusionCoeff = 0.03\n\
             dMetalDiffusionCoeff = 0.05\n\
             dEtaDiffusion = 0.2\n";
    let (p, w) = param_ok(s);
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(p.gas.thermal_diffusion, 0.03);
    assert_eq!(p.gas.metal_diffusion, 0.05);
    assert_eq!(p.gas.eta_diffusion, 0.2);
    // Off by default: no diffusion unless asked for.
    let d = Params::default();
    assert_eq!((d.gas.thermal_diffusion, d.gas.metal_diffusion), (0.0, 0.0));
    let e = param_err("dMetalDiffusionCoeff = -0.01\n").to_string();
    assert!(e.contains("dMetalDiffusionCoeff"), "{e}");
    let e = toml_err("[gas]\nthermal_diffusion = -1\n").to_string();
    assert!(e.contains("thermal_diffusion"), "{e}");
    let e = toml_err("[gas]\neta_diffusion = 0\n").to_string();
    assert!(e.contains("eta_diffusion"), "{e}");
    let e = toml_err("[gas]\nthermal_diffusion_form = \"price\"\n").to_string();
    assert!(e.contains("thermal_diffusion_form"), "{e}");
}

#[test]
fn gasoline_defaults_apply_where_the_file_is_silent() {
    let (p, w) = param_ok("nSteps = 0\n");
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(p.gravity.theta, 0.8);
    assert_eq!(p.run.max_rung, 0);
    assert_eq!(p.run.log_interval, 10);
    assert_eq!(p.run.checkpoint_interval, 10);
    assert_eq!(p.gas.n_smooth, 64);
    // GASOLINE's default: on (a file without gas does no SPH either way).
    assert!(p.gas.enabled);
    assert_eq!((p.gravity.periodic, p.gravity.n_replicas), (None, 0));
    assert_eq!(p.gravity.softening, None);
    // Periodic without sides: GASOLINE's unit box and one replica layer.
    let (p, _) = param_ok("bPeriodic = 1\n");
    assert_eq!((p.gravity.periodic, p.gravity.n_replicas), (Some(1.0), 1));
    // dPeriod sets the sides a dxPeriod does not.
    let (p, _) = param_ok("bPeriodic = 1\ndPeriod = 3\ndxPeriod = 3.0\n");
    assert_eq!(p.gravity.periodic, Some(3.0));
}

#[test]
fn gasoline_box_must_be_cubic_for_gravity() {
    let e = param_err("bPeriodic = 1\ndxPeriod = 30\ndyPeriod = 2\ndzPeriod = 2\n");
    match &e {
        ParamError::Invalid { message, .. } => {
            assert!(message.contains("30 x 2 x 2"), "{message}");
            assert!(message.contains("cubic boxes only"), "{message}");
        }
        other => panic!("{other}"),
    }
    assert_eq!(line(&e), Some(2));
    assert!(e.to_string().starts_with("t.param:2:"), "{e}");
    // A zero side means an open axis in GASOLINE.
    let e = param_err("bPeriodic = 1\ndPeriod = 1\ndzPeriod = 0\n");
    assert!(e.to_string().contains("cubic only"), "{e}");
    assert_eq!(line(&e), Some(3));
    // Sides are ignored, with a note, without bPeriodic.
    let (p, w) = param_ok("dxPeriod = 30\n");
    assert_eq!(p.gravity.periodic, None);
    assert!(w[0].contains("dxPeriod (bPeriodic = 0)"), "{w:?}");
}

#[test]
fn gasoline_errors_name_file_line_and_key() {
    let e = param_err("nSteps = 0\ndTheta = 2\n");
    match &e {
        ParamError::OutOfRange {
            key, value, range, ..
        } => {
            assert_eq!(key, "dTheta (benzine gravity.theta)");
            assert_eq!(value, "2");
            assert_eq!(range, "a number in (0, 1.5]");
        }
        other => panic!("{other}"),
    }
    assert_eq!(line(&e), Some(2));
    assert!(e.to_string().starts_with("t.param:2: dTheta"), "{e}");

    let cases = [
        ("iOrder = 2.5\n", 1, "iOrder (benzine gravity.order)"),
        ("\n\nbDoGas = yes\n", 3, "bDoGas (benzine gas.enabled)"),
        ("dEta = fast\n", 1, "dEta (benzine run.eta)"),
        ("bPeriodic = true\n", 1, "bPeriodic"),
    ];
    for (s, want_line, want_key) in cases {
        let e = param_err(s);
        match &e {
            ParamError::WrongType { key, .. } => assert_eq!(key, want_key, "{s:?}"),
            other => panic!("{s:?}: {other}"),
        }
        assert_eq!(line(&e), Some(want_line), "{s:?}");
    }
    let e = param_err("nBucket = 0\n");
    assert!(matches!(e, ParamError::OutOfRange { .. }), "{e}");
    let e = param_err("nSmooth = -3\n");
    assert!(matches!(e, ParamError::OutOfRange { .. }), "{e}");
    let e = param_err("iMaxRung = 40\n");
    assert!(e.to_string().contains("from 1 to 31"), "{e}");
    // A rule between values is blamed on the GASOLINE key and its line.
    let e = param_err("bDoGravity = 0\nbGravStep = 1\n");
    assert_eq!(line(&e), Some(2));
    assert!(
        e.to_string().contains("bGravStep (benzine run.grav_step)"),
        "{e}"
    );
}

#[test]
fn bad_param_lines_are_errors_with_their_line() {
    let cases = [
        ("dTheta 0.7\n", "expected `key = value`"),
        ("= 0.7\n", "no key"),
        ("dTheta =\n", "no value"),
        ("d Theta = 0.7\n", "letters, digits"),
        ("achInFile = \"a.std\n", "not closed"),
        ("achInFile = a b\n", "one value per line"),
    ];
    for (s, reason_part) in cases {
        let e = param_err(&format!("nSteps = 0\n{s}"));
        match &e {
            ParamError::BadLine { reason, text, .. } => {
                assert!(reason.contains(reason_part), "{s:?}: {reason}");
                assert_eq!(text, s.trim(), "{s:?}");
            }
            other => panic!("{s:?}: {other}"),
        }
        assert_eq!(line(&e), Some(2), "{s:?}");
    }
}

#[test]
fn unsupported_gasoline_choices() {
    let e = param_err("bKDK = 0\n");
    assert!(e.to_string().contains("kick-drift-kick only"), "{e}");
    let e = param_err("bComove = 1\ndHubble0 = 1\nbCannonical = 0\n");
    assert_eq!(line(&e), Some(3));
    let (_, w) = param_ok("bCannonical = 0\n");
    assert!(
        w.iter().any(|w| w.contains("bCannonical = 0 reset to 1")),
        "{w:?}"
    );
    let (_, w) = param_ok("bStandard = 0\n");
    assert!(w.iter().any(|w| w.contains("native-endian")), "{w:?}");
    // nSteps > 0 needs a step.
    let e = param_err("nSteps = 10\n");
    assert!(e.to_string().contains("dDelta > 0"), "{e}");
    assert_eq!(line(&e), Some(1));
    let e = param_err("nSteps = 10\ndDelta = 0\n");
    assert_eq!(line(&e), Some(2));
    // ...unless it is derived from the final redshift.
    let (p, _) = param_ok("nSteps = 10\nbComove = 1\ndHubble0 = 1\ndRedTo = 0\n");
    assert_eq!(p.cosmology.redshift_final, Some(0.0));
    assert_eq!(p.run.dt, Params::default().run.dt);
    // dRedTo has no effect without bComove.
    let (p, w) = param_ok("dRedTo = 2\n");
    assert_eq!(p.cosmology.redshift_final, None);
    assert!(w[0].contains("dRedTo (bComove = 0)"), "{w:?}");
    let (p, w) = param_ok("iMaxRung = 0\n");
    assert_eq!(p.run.max_rung, 0);
    assert!(w.iter().any(|w| w.contains("taken as 1")), "{w:?}");
}

#[test]
fn ignored_gasoline_keys_are_listed_in_one_warning() {
    let s = "dSoftMax = 0.7\nbVDetails = 2\nbDoDensity = 1\nbDoDensity2 = 0\n\
             bParaRead = 0\nbGeometric = 0\ndtheta = 0.5\n";
    let (p, w) = param_ok(s);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains(
            "not implemented by benzine: dSoftMax = 0.7 (line 1), \
             bDoDensity = 1 (line 3), bDoDensity2 = 0 (line 4), dtheta = 0.5 (line 7; \
             did you mean dTheta? keys are case-sensitive)"
        ),
        "{w:?}"
    );
    assert!(
        w[0].contains("harmless: bVDetails, bParaRead, bGeometric"),
        "{w:?}"
    );
    // Keys are case-sensitive: dtheta set nothing.
    assert_eq!(p.gravity.theta, 0.8);
}

#[test]
fn gasoline_units_set_the_gas_constant() {
    // k_B / m_H over G M_sun / kpc with CODATA values (k_B, m_H the
    // hydrogen atom, G, M_sun, kpc in cgs): an independent answer.
    // GASOLINE's rounded constants differ from these by up to 0.2 %
    // (m_H 1.67e-24 against 1.6735e-24), hence the 0.5 % tolerance.
    let k_over_mh = 1.380649e-16 / 1.6735575e-24;
    let g_msol_over_kpc = 6.6743e-8 * 1.98847e33 / 3.0856776e21;
    let want = k_over_mh / g_msol_over_kpc;
    let (p, w) = param_ok("dMsolUnit = 1\ndKpcUnit = 1\n");
    assert!(
        (p.gas.gas_const / want - 1.0).abs() < 5e-3,
        "{} {want}",
        p.gas.gas_const
    );
    assert!(
        w.iter()
            .any(|w| w.contains("the unit system of HDF5 snapshots")),
        "{w:?}"
    );
    // Linear in the length unit, inverse in the mass unit; and it
    // replaces dGasConst as in GASOLINE.
    let (q, w) = param_ok("dMsolUnit = 2\ndKpcUnit = 4\ndGasConst = 7\n");
    assert!((q.gas.gas_const / (2.0 * p.gas.gas_const) - 1.0).abs() < 1e-12);
    assert_eq!(
        (q.run.mass_unit_msun, q.run.length_unit_kpc),
        (Some(2.0), Some(4.0))
    );
    assert!(
        w.iter().any(|w| w.contains("replacing dGasConst = 7")),
        "{w:?}"
    );
    let (r, w) = param_ok("dMsolUnit = 2\n");
    assert_eq!(r.gas.gas_const, Params::default().gas.gas_const);
    assert!(w.iter().any(|w| w.contains("dMsolUnit ignored")), "{w:?}");
    assert_eq!(r.run.mass_unit_msun, None);
    // In TOML the two come together or not at all.
    let e = Params::from_toml_str("[run]\nmass_unit_msun = 1e10\n", "t").unwrap_err();
    assert!(e.to_string().contains("run.length_unit_kpc too"), "{e}");
    let (t, _) = Params::from_toml_str(
        "[run]\nmass_unit_msun = 1e10\nlength_unit_kpc = 1.0\nsnapshot_format = \"hdf5\"\n",
        "t",
    )
    .unwrap();
    assert_eq!(t.run.snapshot_format, super::SnapshotFormat::Hdf5);
    assert!(t.run.units().is_some());
}

#[test]
fn duplicate_gasoline_key_warns_and_the_last_wins() {
    let (p, w) = param_ok("dTheta = 0.5\ndTheta = 0.6\n");
    assert_eq!(p.gravity.theta, 0.6);
    assert!(
        w.iter()
            .any(|w| w.contains("t.param:2: dTheta given again")),
        "{w:?}"
    );
}

/// The reference folder, or `None` (the skip recorded) when it is absent
/// outside CI; see [`benzine_testdata`].
fn reference_dir() -> Option<PathBuf> {
    benzine_testdata::reference("")
}

fn read_reference(dir: &Path, rel: &str) -> (Params, Vec<String>) {
    let path = dir.join(rel);
    let (p, w) = Params::from_file(&path).unwrap_or_else(|e| panic!("{e}"));
    for w in &w {
        eprintln!("{rel}: warning: {w}");
    }
    (p, w)
}

#[test]
fn gasoline_force_test_files() {
    let Some(dir) = reference_dir() else { return };
    let forces = dir.join("gasoline-tests/forces");
    let (np, w) = read_reference(&dir, "gasoline-tests/forces/np/lambs_30K.param");
    assert_eq!(np.gravity.theta, 0.7);
    assert_eq!(np.gravity.periodic, None);
    assert_eq!(np.gravity.n_replicas, 0);
    assert_eq!(np.gravity.softening, Some(0.0));
    assert_eq!(np.run.n_steps, 0);
    assert_eq!(np.run.max_rung, 0);
    assert!(np.gravity.enabled);
    let input = np.run.input.clone().unwrap();
    assert_eq!(input, forces.join("np/../lambs.00200_subsamp_30K"));
    assert!(input.is_file(), "{} is not there", input.display());
    assert_eq!(np.run.output, forces.join("np/lambs_30K"));
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].contains("dDelta = 0"), "{w:?}");
    assert!(w[0].contains("harmless: bDoDensity"), "{w:?}");

    let (per, _) = read_reference(&dir, "gasoline-tests/forces/periodic/lambs_30K.param");
    assert_eq!(per.gravity.periodic, Some(1.0));
    assert_eq!(per.gravity.n_replicas, 1);
    assert_eq!(per.gravity.theta, 0.7);
    assert_eq!(per.gravity.softening, Some(0.0));
    assert_eq!(
        per.run.input.unwrap(),
        forces.join("periodic/../lambs.00200_subsamp_30K")
    );
}

#[test]
fn gasoline_density_test_file() {
    let Some(dir) = reference_dir() else { return };
    let (p, w) = read_reference(&dir, "gasoline-tests/density/density.param");
    assert_eq!(p.gravity.periodic, Some(1.0));
    assert!(!p.gravity.enabled);
    assert_eq!(p.gas.n_smooth, 32);
    assert_eq!(p.run.n_steps, 0);
    assert_eq!(
        p.run.input.unwrap(),
        dir.join("gasoline-tests/density/lambs.00200_subsamp_30K")
    );
    assert_eq!(p.run.output, dir.join("gasoline-tests/density/pkdden"));
    // bDoDensity = 1 asks for a density output benzine does not write.
    assert!(
        w[0].contains("not implemented by benzine: bDoDensity = 1"),
        "{w:?}"
    );
    assert!(p.gas.enabled, "GASOLINE's default bDoGas = 1");
    assert_eq!(w.len(), 1, "{w:?}");
}

#[test]
fn gasoline_shock_tube_file() {
    let Some(dir) = reference_dir() else { return };
    let (p, w) = read_reference(&dir, "flatiron-tests/sod_shocktube/shocktube.param");
    assert_eq!(p.gravity.theta, 0.55);
    // dTheta2 = 0.7 is read (it would apply from a = 1/3 on in a
    // comoving run; this one is not).
    assert_eq!(p.gravity.theta2, Some(0.7));
    assert_eq!(p.gravity.a_switch_theta, 1.0 / 3.0);
    assert!(!p.gravity.enabled);
    // 30 x 2 x 2: not a cube, kept for SPH because gravity is off.
    assert_eq!(p.gravity.periodic, None);
    assert_eq!(p.gas.periodic_box, Some([30.0, 2.0, 2.0]));
    assert_eq!(p.gravity.n_replicas, 1);
    // No bDoGas: SPH is on, GASOLINE's default, so the problem runs as
    // GASOLINE runs it.
    assert!(p.gas.enabled);
    assert!(p.gas.viscosity_limiter);
    assert_eq!(p.gas.model, benzine_sph::GasModel::Adiabatic);
    assert_eq!(p.gas.alpha, 2.0);
    assert_eq!(p.gas.beta, 2.0);
    assert_eq!(p.gas.n_smooth, 64);
    assert_eq!(p.gas.gamma, 1.4);
    assert_eq!(p.gas.gas_const, 0.4);
    assert_eq!(p.gas.mean_molecular_weight, 1.0);
    assert_eq!(p.cosmology.hubble0, 2.894405);
    assert!(!p.cosmology.comoving);
    assert_eq!(p.cosmology.redshift_final, None);
    assert_eq!(p.run.eta, 0.3);
    assert_eq!(p.run.max_rung, 0);
    assert_eq!(p.run.n_steps, 400);
    assert_eq!(p.run.dt, 0.01);
    assert_eq!(p.run.output_interval, 100);
    assert_eq!(p.run.log_interval, 1);
    assert_eq!(p.run.checkpoint_interval, 10000);
    let input = p.run.input.unwrap();
    assert_eq!(
        input,
        dir.join("flatiron-tests/sod_shocktube/shocktube.std")
    );
    assert!(input.is_file());
    assert_eq!(w.len(), 1, "{w:?}");
    for k in ["bViscosityLimiter", "iGasModel"] {
        assert!(!w[0].contains(k), "{k} is read, not ignored: {w:?}");
    }
    assert!(!w[0].contains("dTheta2"), "{w:?}");
    for k in [
        "bParaRead",
        "bVDetails",
        "bOverwrite",
        "dExtraStore",
        "bGeometric",
    ] {
        assert!(w[0].contains(k), "{k} not in {w:?}");
    }
    assert!(w[0].contains("dRedTo (bComove = 0)"), "{w:?}");
}

#[test]
fn gasoline_evrard_collapse_file() {
    let Some(dir) = reference_dir() else { return };
    let (p, w) = read_reference(&dir, "flatiron-tests/evrardcollapse/evrardcollapse.param");
    assert_eq!(p.gravity.theta, 0.55);
    assert!(p.gravity.enabled && p.gas.enabled);
    assert_eq!(p.gravity.periodic, None);
    assert_eq!(p.gravity.n_replicas, 0);
    assert_eq!(p.gravity.softening, None);
    assert_eq!((p.gas.alpha, p.gas.beta), (1.0, 2.0));
    assert_eq!(p.gas.n_smooth, 32);
    assert_eq!(p.gas.eta_courant, 0.2);
    assert_eq!(p.gas.gamma, 1.66667);
    assert_eq!(p.gas.gas_const, 0.66667);
    assert_eq!(p.run.max_rung, 9);
    assert_eq!(p.run.eta, 0.3);
    assert_eq!(p.run.n_steps, 30);
    assert_eq!(p.run.dt, 0.0258);
    assert_eq!(p.run.output_interval, 10);
    assert_eq!(p.cosmology.hubble0, 1.0);
    let input = p.run.input.unwrap();
    assert!(input.is_file(), "{}", input.display());
    assert_eq!(p.gas.h_min_over_soft, 0.25);
    assert_eq!(p.gas.model, benzine_sph::GasModel::Adiabatic);
    assert!(p.gas.viscosity_limiter);
    assert_eq!(w.len(), 1, "{w:?}");
    // iViscosityLimiter = 1 (Balsara's, the only type) is harmless;
    // bGasAdiabatic and dhMinOverSoft are read.
    assert!(
        w[0].contains("harmless: ") && w[0].contains("iViscosityLimiter"),
        "{w:?}"
    );
    for k in ["bGasAdiabatic", "dhMinOverSoft"] {
        assert!(!w[0].contains(k), "{k} is read, not ignored: {w:?}");
    }
}

/// A fresh folder under the system's temporary directory.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let d = std::env::temp_dir().join(format!("benzine-params-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        TempDir(d)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn from_file_dispatches_on_the_extension_and_resolves_paths() {
    let t = TempDir::new("dispatch");
    let d = &t.0;
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let toml_text = "[run]\ninput = \"ic/a.std\"\noutput = \"/abs/out\"\n";
    let (p, w) = Params::from_file(write("a.toml", toml_text)).unwrap();
    assert!(w.is_empty());
    assert_eq!(p.run.input.unwrap(), d.join("ic/a.std"));
    assert_eq!(p.run.output, Path::new("/abs/out"));
    // Not given: the default output stays as it is.
    let (p, _) = Params::from_file(write("b.toml", "")).unwrap();
    assert_eq!(p.run.output, Params::default().run.output);

    let (p, _) =
        Params::from_file(write("a.param", "achInFile = x.std\nachOutName = o\n")).unwrap();
    assert_eq!(p.run.input.unwrap(), d.join("x.std"));
    assert_eq!(p.run.output, d.join("o"));
    // Upper-case extension.
    let (p, _) = Params::from_file(write("c.PARAM", "dTheta = 0.5\n")).unwrap();
    assert_eq!(p.gravity.theta, 0.5);

    let (p, w) = Params::from_file(write("a.cfg", "[gravity]\ntheta = 0.4\n")).unwrap();
    assert_eq!(p.gravity.theta, 0.4);
    assert!(w[0].contains("read as TOML"), "{w:?}");
    // A GASOLINE file under another name fails as TOML, and says why.
    let e = Params::from_file(write("b.cfg", "dTheta = 0.5\nachInFile = a b\n")).unwrap_err();
    assert!(e.to_string().contains("must end in .param"), "{e}");

    let missing = d.join("missing.toml");
    let e = Params::from_file(&missing).unwrap_err();
    assert!(matches!(e, ParamError::Io { .. }));
    assert!(
        e.to_string().contains(&missing.display().to_string()),
        "{e}"
    );
}

#[test]
fn set_from_the_command_line() {
    let mut p = Params::default();
    p.set("gravity.theta=0.5", "--set").unwrap();
    assert_eq!(p.gravity.theta, 0.5);
    // A bare word is a string; a quoted one too.
    p.set("gas.kernel=wendland_c4", "--set").unwrap();
    assert_eq!(p.gas.kernel, benzine_sph::Kernel::WendlandC4);
    p.set("gas.kernel = \"m4\"", "--set").unwrap();
    assert_eq!(p.gas.kernel, benzine_sph::Kernel::CubicSpline);
    p.set("run.n_steps=12", "--set").unwrap();
    assert_eq!(p.run.n_steps, 12);
    // Errors name the origin and the key.
    let e = p.set("gravity.thetta=0.5", "--set").unwrap_err();
    assert!(
        e.to_string().contains("--set") && e.to_string().contains("gravity.theta"),
        "{e}"
    );
    let e = p.set("gravity.theta=2.0", "--set").unwrap_err();
    assert!(matches!(e, ParamError::OutOfRange { .. }), "{e}");
    assert!(e.to_string().contains("gravity.theta"), "{e}");
    let e = p.set("run.n_steps=many", "--set").unwrap_err();
    assert!(matches!(e, ParamError::WrongType { .. }), "{e}");
    let e = p.set("gas.kernel=cubic", "--set").unwrap_err();
    assert!(e.to_string().contains("gas.kernel"), "{e}");
    let e = p.set("gravity", "--set").unwrap_err();
    assert!(e.to_string().contains("table.key=value"), "{e}");
    let e = p.set("grav.theta=0.5", "--set").unwrap_err();
    assert!(matches!(e, ParamError::UnknownTable { .. }), "{e}");
    // A value out of range is refused before it is assigned.
    assert_eq!(p.gravity.theta, 0.5);
}

#[test]
fn the_cell_cell_walk_is_chosen_by_name_and_its_limits_are_rules() {
    use benzine_tree::gravity::Walk;
    let (p, _) = Params::from_toml_str("[gravity]\nwalk = \"fmm\"\n", "t.toml").unwrap();
    assert_eq!(p.gravity.walk, Walk::CellCell);
    // No relative criterion by default with it, even in comoving runs.
    assert_eq!(p.gravity.rel_tol_for(true), None);
    let (p, _) = Params::from_toml_str("[gravity]\nwalk = \"particle_cell\"\n", "t.toml").unwrap();
    assert_eq!(p.gravity.walk, Walk::ParticleCell);
    for (s, want) in [
        ("[gravity]\nwalk = \"fmm\"\nperiodic = 10.0\n", "periodic"),
        ("[gravity]\nwalk = \"fmm\"\nrel_tol = 0.01\n", "rel_tol"),
        ("[run]\nranks = 2\n[gravity]\nwalk = \"fmm\"\n", "ranks"),
    ] {
        let e = toml_err(s);
        let msg = e.to_string();
        assert!(
            msg.contains("gravity.walk") && msg.contains(want),
            "{s}: {msg}"
        );
    }
    let e = toml_err("[gravity]\nwalk = \"dual\"\n");
    assert!(e.to_string().contains("fmm"), "{e}");
    // rel_tol = 0 (off) is allowed with it.
    Params::from_toml_str("[gravity]\nwalk = \"fmm\"\nrel_tol = 0\n", "t.toml").unwrap();
}
