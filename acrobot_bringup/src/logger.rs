//! A minimal stderr logger for the `log` records of rustdds / ros2-client, off unless
//! `ACROBOT_LOG` is set: `ACROBOT_LOG=debug` or `ACROBOT_LOG=info:rustdds::security` (level, then
//! an optional module prefix). For debugging DDS (e.g. security handshakes); never on by default.

struct Logger {
    level: log::LevelFilter,
    prefix: String,
}

impl log::Log for Logger {
    fn enabled(&self, m: &log::Metadata) -> bool {
        m.level() <= self.level && m.target().starts_with(&self.prefix)
    }
    fn log(&self, r: &log::Record) {
        if self.enabled(r.metadata()) {
            eprintln!("[{} {}] {}", r.level(), r.target(), r.args());
        }
    }
    fn flush(&self) {}
}

/// Install the logger when `ACROBOT_LOG` asks for it.
pub fn init_from_env() {
    let Ok(spec) = std::env::var("ACROBOT_LOG") else { return };
    let (lvl, prefix) = spec.split_once(':').unwrap_or((spec.as_str(), ""));
    let level = lvl.parse().unwrap_or(log::LevelFilter::Info);
    if log::set_boxed_logger(Box::new(Logger { level, prefix: prefix.to_string() })).is_ok() {
        log::set_max_level(level);
    }
}
