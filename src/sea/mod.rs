//! `sea`: the open replacement for OrcaFlex. From sea-state parameters (Hs, Tz, seed) it synthesises a
//! JONSWAP wave record and integrates the Cummins equation of a moored semi-submersible (surge, heave,
//! pitch, head seas), producing the labelled records of DESIGN.md. No HTTP or SQL here.
//!
//! Conventions, owned here and used by every file of the module:
//! - Axes: right-handed, x along the direction of wave propagation (heading 0 = waves travelling toward
//!   +x, WAMIT's beta = 0), y to port, z up; origin on the still-water line at the WAMIT body origin,
//!   which is the reference point of every motion, force and of `eta`.
//! - Degrees of freedom: surge x1 (m), heave x3 (m), pitch x5 (rad, right-handed about +y, so a positive
//!   pitch puts the +x end down). Internal arrays of 3 hold [surge, heave, pitch].
//! - Time convention of WAMIT: a quantity with complex amplitude Z is Re{Z e^{+i omega t}}; a wave
//!   eta = Re{a e^{i omega t}} at the origin gives the force Re{X a e^{i omega t}}.
//! - SI units inside (m, s, kg, N, rad); the dataset boundary converts pitch to deg and tension to kN.
// Matrix and tap loops are written with indices so they read like the equations they implement.
#![allow(clippy::needless_range_loop)]
mod cases;
mod catenary;
pub mod ceiling;
mod drift;
mod error;
mod excitation;
mod fft;
mod generate;
mod lumped;
mod mooring;
mod motion;
mod platform;
mod radiation;
mod record;
mod spectrum;
mod wamit;
mod waves;

/// The split fractions a simulation request assigns: the dataset's own type.
pub use crate::dataset::SplitFractions;
pub use cases::{
    case_recipe, case_recipe_with, north_atlantic_scatter, CaseRecipe, CaseSplitSizes,
    SeaStateCount, SCATTER_COUNTS, SCATTER_TZ_S,
};
pub use catenary::{solve_catenary, LineEnd, LineProperties};
pub use drift::newman_drift_spectra;
pub use error::SeaError;
pub use excitation::{excitation_rad_s, ExcitationTable};
pub use fft::{Complex, FftPlan};
pub use generate::{
    generate, generate_with, planned_records, record_seed, CaseRequest, SimOptions,
    SimulateRequest, MAX_RECORDS, SIMULATOR_REVISION,
};
pub use lumped::{
    simulate_prescribed, FairleadLoad, LineScratch, LineSpec, LineState, LumpedLine,
    LumpedLineConfig,
};
pub use mooring::{
    DynamicMooring, MooringConfig, MooringLine, MooringLoad, MooringModel, MooringSystem,
};
pub use motion::{CumminsModel, DragElement, ForceHistory, InitialState, MotionHistory};
pub use platform::{HydroDatabase, WamitTexts, WamitUnits, DOF3};
pub use radiation::RetardationKernel;
pub use record::{orcaflex_ramp, HullDrag, InitialConditions, Record, SimConfig, Simulator};
pub use spectrum::{dnv_gamma, jonswap_density, tz_over_tp, SeaState, SpectrumOptions, G_M_S2};
pub use waves::{WaveComponents, WaveGrid};
