//! One RTDE client session on the emulated controller: version negotiation, recipes,
//! start and pause, inputs written into the controller, outputs sent at the asked rate.

use super::controller::{Controller, Snapshot, input_type, output};
use super::net::Conn;
use spinetwin_protocols::rtde::message::{Reply, Request, Text};
use spinetwin_protocols::rtde::recipe::{Recipe, VarType};
use spinetwin_protocols::rtde::wire::Deframer;

/// A client's session.
#[derive(Debug)]
pub struct Session {
    /// The connection.
    pub conn: Conn,
    deframer: Deframer,
    version_ok: bool,
    outputs: Option<(Recipe, f64)>,
    inputs: Vec<Recipe>,
    started: bool,
    next_send: f64,
    next_recipe: u8,
}

impl Session {
    /// A new session on `conn`.
    pub fn new(conn: Conn) -> Self {
        Self {
            conn,
            deframer: Deframer::new(),
            version_ok: false,
            outputs: None,
            inputs: Vec::new(),
            started: false,
            next_send: 0.0,
            next_recipe: 1,
        }
    }

    /// Whether this session holds input `name`.
    pub fn holds(&self, name: &str) -> bool {
        self.inputs
            .iter()
            .any(|r| r.names.iter().any(|n| n == name))
    }

    fn reply(&mut self, r: &Reply) {
        match r.encode() {
            Ok(b) => self.conn.send(&b),
            Err(_) => self.conn.close(),
        }
    }

    fn text(&mut self, message: &str) {
        self.reply(&Reply::Text(Text {
            message: message.into(),
            source: "spinetwin-emulator".into(),
            level: 1,
        }));
    }

    /// Read and answer what the client sent. `others_hold(name)`: whether another
    /// session holds an input. `max_hz`: the controller's rate.
    pub fn serve(
        &mut self,
        ctl: &mut Controller,
        t: f64,
        max_hz: f64,
        version: [u32; 4],
        others_hold: &dyn Fn(&str) -> bool,
    ) {
        let mut bytes = Vec::new();
        self.conn.read_available(&mut bytes);
        self.deframer.push(&bytes);
        loop {
            let p = match self.deframer.next_package() {
                Ok(Some(p)) => p,
                Ok(None) => break,
                Err(_) => {
                    self.conn.close();
                    return;
                }
            };
            let req = match Request::decode(&p) {
                Ok(r) => r,
                Err(e) => {
                    self.text(&format!("bad request: {e}"));
                    continue;
                }
            };
            match req {
                Request::ProtocolVersion(v) => {
                    self.version_ok = v == spinetwin_protocols::rtde::PROTOCOL_VERSION;
                    let ok = self.version_ok;
                    self.reply(&Reply::ProtocolVersion(ok));
                }
                Request::ControllerVersion => self.reply(&Reply::ControllerVersion(version)),
                Request::SetupOutputs { frequency, names } => {
                    let snap = Snapshot::default();
                    let types: Vec<String> = names
                        .iter()
                        .map(|n| {
                            output(n, &snap)
                                .map_or("NOT_FOUND".into(), |v| v.var_type().name().into())
                        })
                        .collect();
                    let id = self.next_recipe;
                    if let Ok(r) = Recipe::from_reply(id, &names, &types) {
                        self.next_recipe = self.next_recipe.wrapping_add(1).max(1);
                        self.outputs = Some((r, frequency.min(max_hz)));
                    }
                    self.reply(&Reply::OutputRecipe { recipe: id, types });
                }
                Request::SetupInputs { names } => {
                    let types: Vec<String> = names
                        .iter()
                        .map(|n| match input_type(n) {
                            None => "NOT_FOUND".into(),
                            Some(_) if others_hold(n) => "IN_USE".into(),
                            Some(t) => t.name().into(),
                        })
                        .collect();
                    match Recipe::from_reply(self.next_recipe, &names, &types) {
                        Ok(r) => {
                            let id = r.id;
                            self.next_recipe = self.next_recipe.wrapping_add(1).max(1);
                            self.inputs.push(r);
                            self.reply(&Reply::InputRecipe { recipe: id, types });
                        }
                        Err(_) => self.reply(&Reply::InputRecipe { recipe: 0, types }),
                    }
                }
                Request::Start => {
                    let ok = self.version_ok && self.outputs.is_some();
                    self.started = ok;
                    self.next_send = t;
                    self.reply(&Reply::Start(ok));
                }
                Request::Pause => {
                    self.started = false;
                    self.reply(&Reply::Pause(true));
                }
                Request::Data { .. } if !self.started => {
                    // UR's client never sends inputs before Start; the emulator takes
                    // none, so a driver that does is seen writing into nothing.
                    ctl.ignored_inputs += 1;
                }
                Request::Data { recipe, values } => {
                    let Some(r) = self.inputs.iter().find(|r| r.id == recipe) else {
                        self.text(&format!("data for unknown input recipe {recipe}"));
                        continue;
                    };
                    match r.decode(&values) {
                        Ok(vals) => {
                            for (n, v) in r.names.iter().zip(vals) {
                                ctl.write_input(n, v);
                            }
                        }
                        Err(e) => {
                            let msg = format!("bad input package: {e}");
                            self.text(&msg);
                        }
                    }
                }
                Request::Text(_) => {}
            }
        }
    }

    /// Send the outputs if one is due at `t`.
    pub fn publish(&mut self, snap: &Snapshot, t: f64) {
        let Some((recipe, hz)) = &self.outputs else {
            return;
        };
        if !self.started || t + 1e-9 < self.next_send {
            return;
        }
        self.next_send = (self.next_send + 1.0 / hz).max(t);
        let values: Option<Vec<_>> = recipe.names.iter().map(|n| output(n, snap)).collect();
        let Some(values) = values else { return };
        let Ok(bytes) = recipe.encode(&values) else {
            return;
        };
        let id = recipe.id;
        self.reply(&Reply::Data {
            recipe: id,
            values: bytes,
        });
    }
}

/// Every output type the emulator can send (for the tests).
pub fn output_type(name: &str) -> Option<VarType> {
    output(name, &Snapshot::default()).map(|v| v.var_type())
}
