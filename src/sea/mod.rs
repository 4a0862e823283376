//! The sea-state and platform-response simulator: JONSWAP spectra, wave synthesis, the WAMIT hydrodynamic
//! database, Cummins-equation time integration with radiation memory, slow drift, drag and catenary mooring.
