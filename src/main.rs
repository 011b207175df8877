fn main() -> std::process::ExitCode {
    match polyfeat::cli::run() {
        Ok(code) => code,
        Err(polyfeat::cli::CliError::Usage(e)) => {
            eprint!("{}", e.render());
            std::process::ExitCode::from(polyfeat::cli::EXIT_UNREADABLE)
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(e.exit_code())
        }
    }
}
