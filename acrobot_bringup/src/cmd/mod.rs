//! One module per subcommand.

pub mod bag;
pub mod compare;
pub mod demo;
pub mod gym;
pub mod hybrid;
pub mod keystore;
pub mod lqr;
pub mod model;
pub mod node;
pub mod passive;
pub mod report;
pub mod rl;
pub mod rl_node;
pub mod robustness;
pub mod run;
pub mod sweep;
pub mod swingup;
pub mod track;
