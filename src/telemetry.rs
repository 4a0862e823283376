//! Process-wide logging: `tracing` to stderr, filtered by `RUST_LOG` (default: info for seakeep and the
//! HTTP trace layer), as JSON lines when `SEAKEEP_LOG_FORMAT=json` for log collectors.

use tracing_subscriber::{fmt, EnvFilter};

pub fn init() {
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new("seakeep=info,tower_http=info,sqlx=warn"));
    let json = std::env::var("SEAKEEP_LOG_FORMAT").is_ok_and(|v| v.eq_ignore_ascii_case("json"));
    let builder = fmt().with_env_filter(filter).with_writer(std::io::stderr);
    // try_init: a second call (tests, embedding) keeps the first subscriber instead of panicking.
    let _ = if json {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}
