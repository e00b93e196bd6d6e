//! The `cfswarm` binary: parse the command line and hand off to the library.

fn main() -> std::process::ExitCode {
    cfswarm::cli::main()
}
