//! `tlpm`: see `tlpm --help` and `docs/cli.md`. `tlpm serve …` runs the server
//! (the same as `tlpm-server …`), so that `tlpm demo` and `tlpm bench` can start one from this
//! executable alone.

fn main() {
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let code = if args.get(1).is_some_and(|a| a == "serve") {
        let mut server_args = vec![std::ffi::OsString::from("tlpm serve")];
        server_args.extend(args.into_iter().skip(2));
        tlpm_server::cli::main_with_args(server_args)
    } else {
        tlpm::cli::main_with_args(args)
    };
    std::process::exit(code);
}
