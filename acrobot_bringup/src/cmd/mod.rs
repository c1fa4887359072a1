//! One module per subcommand.

pub mod model;
pub mod passive;
pub mod lqr;
