//! gmpc-runtime: runs a compiled DAE — consistent initialisation, integration with diffsol
//! (semi-explicit index-1 form with a singular mass matrix), schedules and results.
//!
//! Not built yet: see issue "Runtime: initialisation, DAE integration, schedules and `gmpc simulate`".
