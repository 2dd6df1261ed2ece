//! Run parameters: one struct per TOML table, every field with a unit, a
//! default and a check. (Parsing, validation, `--explain` and GASOLINE
//! `.param` reading are being written; the fields below are the contract.)

use std::path::PathBuf;

/// All parameters of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    /// `[run]`: steps, output, time-step criteria.
    pub run: RunParams,
    /// `[gravity]`: tree gravity and softening.
    pub gravity: GravityParams,
    /// `[cosmology]`: comoving integration.
    pub cosmology: CosmologyParams,
    /// `[gas]`: SPH (used by later issues).
    pub gas: GasParams,
}

/// `[run]` parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct RunParams {
    /// Initial conditions (Tipsy binary); GASOLINE `achInFile`.
    pub input: Option<PathBuf>,
    /// Output base name; snapshots are `output.%06d`; GASOLINE `achOutName`.
    pub output: PathBuf,
    /// Number of base steps; GASOLINE `nSteps`.
    pub n_steps: u64,
    /// Base (largest) time step, code time units; GASOLINE `dDelta`. In
    /// comoving runs with `redshift_final` set, the step is derived instead.
    pub dt: f64,
    /// Deepest rung: the smallest step is `dt / 2^max_rung`; GASOLINE `iMaxRung`.
    pub max_rung: u8,
    /// Accuracy parameter eta of the time-step criteria; GASOLINE `dEta`.
    pub eta: f64,
    /// Use eta sqrt(eps / |a|); GASOLINE `bEpsAccStep`.
    pub eps_acc_step: bool,
    /// Use eta sqrt(r_ij^3 / (m_i + m_j)) from the walk; GASOLINE `bGravStep`.
    pub grav_step: bool,
    /// Use eta / sqrt(G rho); GASOLINE `bDensityStep`.
    pub density_step: bool,
    /// Write a snapshot every this many base steps (0: only at the end);
    /// GASOLINE `iOutInterval`.
    pub output_interval: u64,
    /// Log every this many base steps; GASOLINE `iLogInterval`.
    pub log_interval: u64,
    /// Checkpoint every this many base steps (0: never); GASOLINE `iCheckInterval`.
    pub checkpoint_interval: u64,
    /// Rayon threads per rank (0: all cores).
    pub threads: usize,
    /// Ranks of the threads backend.
    pub ranks: usize,
}

/// `[gravity]` parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct GravityParams {
    /// Compute gravity at all; GASOLINE `bDoGravity`.
    pub enabled: bool,
    /// Opening angle; GASOLINE `dTheta`.
    pub theta: f64,
    /// Multipole order 1..4; GASOLINE `iOrder`.
    pub order: u8,
    /// Softening eps for every particle when set (code length, comoving in
    /// cosmological runs); otherwise the input file's; GASOLINE `dSoft`.
    pub softening: Option<f64>,
    /// Gravitational constant, code units.
    pub g: f64,
    /// Bucket size.
    pub n_bucket: usize,
    /// Periodic box side (code length), `None` for open boundaries;
    /// GASOLINE `bPeriodic` with `dPeriod`/`dxPeriod`.
    pub periodic: Option<f64>,
    /// Replica layers of the periodic walk; GASOLINE `nReplicas`.
    pub n_replicas: usize,
}

/// `[cosmology]` parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct CosmologyParams {
    /// Comoving integration; GASOLINE `bComove`.
    pub comoving: bool,
    /// Hubble constant in code units; GASOLINE `dHubble0`.
    pub hubble0: f64,
    /// Matter density parameter; GASOLINE `dOmega0`.
    pub omega_matter: f64,
    /// Cosmological-constant density parameter; GASOLINE `dLambda`.
    pub omega_lambda: f64,
    /// Radiation density parameter.
    pub omega_radiation: f64,
    /// Final redshift; GASOLINE `dRedTo`.
    pub redshift_final: Option<f64>,
}

/// `[gas]` parameters (SPH, later issues).
#[derive(Clone, Debug, PartialEq)]
pub struct GasParams {
    /// Do SPH; GASOLINE `bDoGas`.
    pub enabled: bool,
    /// Neighbours per smoothing sphere; GASOLINE `nSmooth`.
    pub n_smooth: usize,
    /// Courant factor; GASOLINE `dEtaCourant`.
    pub eta_courant: f64,
    /// Viscosity alpha; GASOLINE `dConstAlpha`.
    pub alpha: f64,
    /// Viscosity beta; GASOLINE `dConstBeta`.
    pub beta: f64,
    /// Adiabatic index; GASOLINE `dConstGamma`.
    pub gamma: f64,
    /// Gas constant in code units; GASOLINE `dGasConst`.
    pub gas_const: f64,
    /// Mean molecular weight; GASOLINE `dMeanMolWeight`.
    pub mean_molecular_weight: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            run: RunParams {
                input: None,
                output: PathBuf::from("benzine"),
                n_steps: 0,
                dt: 0.01,
                max_rung: 8,
                eta: 0.1,
                eps_acc_step: true,
                grav_step: false,
                density_step: false,
                output_interval: 0,
                log_interval: 1,
                checkpoint_interval: 0,
                threads: 0,
                ranks: 1,
            },
            gravity: GravityParams {
                enabled: true,
                theta: 0.7,
                order: 4,
                softening: None,
                g: 1.0,
                n_bucket: 8,
                periodic: None,
                n_replicas: 1,
            },
            cosmology: CosmologyParams {
                comoving: false,
                hubble0: 0.0,
                omega_matter: 1.0,
                omega_lambda: 0.0,
                omega_radiation: 0.0,
                redshift_final: None,
            },
            gas: GasParams {
                enabled: false,
                n_smooth: 32,
                eta_courant: 0.4,
                alpha: 1.0,
                beta: 2.0,
                gamma: 5.0 / 3.0,
                gas_const: 1.0,
                mean_molecular_weight: 1.0,
            },
        }
    }
}
