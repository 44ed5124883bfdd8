//! Test fixture: a pose controller that crashes (exit code 1) right after it
//! starts, every time. The launcher must restart it per policy and give up
//! at its cap.

fn main() {
    eprintln!("crash_controller: crashing on purpose");
    std::process::exit(1);
}
