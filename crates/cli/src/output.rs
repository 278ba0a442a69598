//! How commands talk to the user: text or a JSON summary on stdout, progress and errors on
//! stderr.

use serde_json::Value;

pub struct Ctx {
    pub json: bool,
}

impl Ctx {
    /// Prints the human-readable text, or the JSON summary with `--json`.
    pub fn report(&self, text: &str, summary: &Value) {
        if self.json {
            println!("{}", serde_json::to_string_pretty(summary).expect("JSON values serialise"));
        } else {
            print!("{text}");
            if !text.ends_with('\n') {
                println!();
            }
        }
    }

    /// A progress line on stderr (kept off stdout so `--json` output stays parseable).
    #[allow(dead_code)]
    pub fn progress(&self, msg: &str) {
        eprintln!("{msg}");
    }

    /// Reports an error: the whole cause chain on stderr, and a JSON object on stdout with `--json`.
    pub fn fail(&self, e: &anyhow::Error) {
        // thiserror messages already include their source; drop causes repeated verbatim.
        let mut chain: Vec<String> = Vec::new();
        for c in e.chain() {
            let s = c.to_string();
            if !chain.last().is_some_and(|prev| prev.ends_with(&s)) {
                chain.push(s);
            }
        }
        eprintln!("error: {}", chain.join(": "));
        if self.json {
            let kind = e.downcast_ref::<sinterscale_core::InputError>().map(|i| i.kind()).unwrap_or("error");
            println!("{}", serde_json::json!({ "error": chain.join(": "), "kind": kind }));
        }
    }
}
