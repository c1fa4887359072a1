//! One module per subcommand.

pub mod model;
pub mod passive;
pub mod swingup;
pub mod gym;
pub mod rl;
pub mod lqr;
pub mod bag;
pub mod compare;
pub mod track;
pub mod hybrid;
pub mod hybrid_rl;
pub mod rl_node;
