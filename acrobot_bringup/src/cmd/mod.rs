//! One module per subcommand.

pub mod model;
pub mod passive;
pub mod lqr;
pub mod gym;
pub mod rl;
pub mod swingup;
pub mod bag;
pub mod compare;
pub mod report;
pub mod node;
pub mod track;
pub mod run;
pub mod hybrid;
pub mod robustness;
pub mod rl_node;
pub mod demo;
pub mod keystore;
