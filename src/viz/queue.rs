//! A bounded queue between the control loop and the logging thread. On a real-time
//! clock the sender never waits: when the queue is full the message is dropped and
//! counted. On a simulated clock waiting costs nothing but wall time, so the sender
//! waits for room and the stream is complete.

use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};

/// Messages that were not sent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Dropped {
    /// Frames.
    pub frames: u64,
    /// Everything else.
    pub other: u64,
}

impl Dropped {
    /// All of them.
    pub fn total(&self) -> u64 {
        self.frames + self.other
    }
}

/// The sending end.
pub struct Lossy<T> {
    tx: SyncSender<T>,
    wait: bool,
    dropped: Dropped,
}

impl<T> Lossy<T> {
    /// A queue of `capacity` messages and its receiving end; `wait`: whether
    /// [`Lossy::send`] waits for room (simulated clock) or drops (real time).
    pub fn bounded(capacity: usize, wait: bool) -> (Self, Receiver<T>) {
        let (tx, rx) = sync_channel(capacity);
        (
            Self {
                tx,
                wait,
                dropped: Dropped::default(),
            },
            rx,
        )
    }

    /// Queue `msg` if there is room, else wait or drop it; a dropped message counts as
    /// `frames` frames and `messages - frames` others. A receiver that has gone also
    /// counts as dropped.
    pub fn send(&mut self, msg: T, frames: u64, messages: u64) {
        let sent = if self.wait {
            self.tx
                .send(msg)
                .map_err(|e| TrySendError::Disconnected(e.0))
        } else {
            self.tx.try_send(msg)
        };
        match sent {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped.frames += frames;
                self.dropped.other += messages.saturating_sub(frames);
            }
        }
    }

    /// Queue `msg`, waiting for room whatever the clock (outside the control loop only).
    pub fn send_blocking(&mut self, msg: T) {
        if self.tx.send(msg).is_err() {
            self.dropped.other += 1;
        }
    }

    /// What was dropped so far.
    pub fn dropped(&self) -> Dropped {
        self.dropped
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_stalled_receiver_never_holds_the_sender_up() {
        let (mut q, rx) = Lossy::bounded(3, false);
        // Nobody reads: the first three fit, the rest are dropped at once.
        for i in 0..10 {
            q.send(i, u64::from(i % 2 == 0), 1);
        }
        assert_eq!(
            q.dropped(),
            Dropped {
                frames: 3,
                other: 4
            }
        );
        let got: Vec<i32> = rx.try_iter().collect();
        assert_eq!(got, vec![0, 1, 2]);
        // Room again after reading.
        q.send(10, 1, 1);
        assert_eq!(rx.try_recv().unwrap(), 10);
        drop(rx);
        q.send(11, 0, 1);
        q.send_blocking(12);
        assert_eq!(q.dropped().total(), 9);
    }

    #[test]
    fn on_a_simulated_clock_the_sender_waits_and_nothing_is_lost() {
        let (mut q, rx) = Lossy::bounded(2, true);
        let reader = std::thread::spawn(move || {
            let mut got = Vec::new();
            for v in rx {
                std::thread::sleep(std::time::Duration::from_millis(1));
                got.push(v);
            }
            got
        });
        for i in 0..50 {
            q.send(i, 1, 1);
        }
        assert_eq!(q.dropped().total(), 0);
        drop(q);
        assert_eq!(reader.join().unwrap(), (0..50).collect::<Vec<_>>());
    }
}
