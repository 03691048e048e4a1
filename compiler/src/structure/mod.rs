//! Structural analysis of equation systems on integer graphs.
//!
//! Why a separate module: matching, Dulmage–Mendelsohn, block-triangular ordering and index
//! reduction only need to know *which* variables occur in *which* equations, never the
//! expressions themselves (the ModelingToolkit "structure apart from expressions" principle).
//! Every algorithm here works on an [`Incidence`] graph with typed `u32` indices
//! ([`EqIdx`], [`VarIdx`]), is iterative (no recursion, so 10⁵ equations cannot overflow the
//! stack) and breaks ties deterministically (lowest index first), so results are reproducible.
//!
//! One algorithm per file:
//! - [`incidence`]: compact CSR bipartite graph equations × variables and its transpose;
//! - [`matching`]: Hopcroft–Karp maximum matching;
//! - [`dm`]: Dulmage–Mendelsohn coarse decomposition and a König minimum vertex cover;
//! - [`blt`]: block lower-triangular order by Tarjan's strongly connected components;
//! - [`index`]: index-1 check, Pantelides' algorithm and dummy-derivative selection;
//! - [`report`]: [`StructuralReport`], the diagnostic-friendly summary the flattener maps to names.

pub mod blt;
pub mod dm;
pub mod idx;
pub mod incidence;
pub mod index;
pub mod matching;
pub mod report;

pub use blt::{Block, BlockOrder, block_triangular};
pub use dm::{DmDecomposition, DmPart, Part};
pub use idx::{BlockIdx, EqIdx, VarIdx};
pub use incidence::{Incidence, IncidenceBuilder, IncidenceError};
pub use index::{DaeStructure, DaeStructureError, IndexError, IndexReduction, check_index_one};
pub use matching::Matching;
pub use report::{StructuralReport, analyze};
