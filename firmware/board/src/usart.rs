//! USART1 at 1 Mbaud, 8N1, interrupt-driven in both directions
//! (ATmega32U4 datasheet section 18: U2X1 = 1 and UBRR1 = 1 give exactly
//! 1 Mbaud at 16 MHz, table 18-12).

use crate::regs::{self, write_reg};
use avr_device::interrupt::{self, Mutex};
use core::cell::RefCell;
use heapless::Deque;
use mocas_firmware::Transport;

/// Room for three largest frames: a sample (≤ 60 bytes, typically 28) takes
/// 0.28 ms at 1 Mbaud, so at 1 kHz the queue stays short.
const TX_QUEUE: usize = 192;
const RX_QUEUE: usize = 32;

const RXCIE1: u8 = 1 << 7;
const UDRIE1: u8 = 1 << 5;
const RXEN1: u8 = 1 << 4;
const TXEN1: u8 = 1 << 3;
const U2X1: u8 = 1 << 1;
const UCSZ_8BIT: u8 = 0b011 << 1;
const TXC1: u8 = 1 << 6;

static TX: Mutex<RefCell<Deque<u8, TX_QUEUE>>> = Mutex::new(RefCell::new(Deque::new()));
static RX: Mutex<RefCell<Deque<u8, RX_QUEUE>>> = Mutex::new(RefCell::new(Deque::new()));

/// The serial transport.
pub struct Usart1 {
    _private: (),
}

impl Usart1 {
    /// Configures USART1 at 1 Mbaud with receive interrupts on.
    pub fn new() -> Self {
        let u = regs::usart1();
        u.ubrr1().write(|w| unsafe { w.bits(1) });
        write_reg!(u.ucsr1a(), U2X1);
        write_reg!(u.ucsr1c(), UCSZ_8BIT);
        write_reg!(u.ucsr1b(), RXCIE1 | RXEN1 | TXEN1);
        Usart1 { _private: () }
    }

    /// Moves received bytes into `out`; returns how many.
    pub fn receive(&mut self, out: &mut [u8]) -> usize {
        interrupt::free(|cs| {
            let mut rx = RX.borrow(cs).borrow_mut();
            let mut n = 0;
            while n < out.len() {
                match rx.pop_front() {
                    Some(b) => {
                        out[n] = b;
                        n += 1;
                    }
                    None => break,
                }
            }
            n
        })
    }

    /// Whether received bytes are waiting (checked inside a critical section
    /// by the sleep loop).
    pub fn has_input(cs: interrupt::CriticalSection) -> bool {
        !RX.borrow(cs).borrow().is_empty()
    }

    /// Waits until every queued byte has left the shift register.
    pub fn flush(&mut self) {
        loop {
            let empty = interrupt::free(|cs| TX.borrow(cs).borrow().is_empty());
            let u = regs::usart1();
            if empty && u.ucsr1a().read().bits() & TXC1 != 0 {
                return;
            }
            if empty && u.ucsr1b().read().bits() & UDRIE1 == 0 {
                // Nothing queued and nothing was sent since TXC was cleared.
                avr_device::asm::delay_cycles(200);
                return;
            }
        }
    }
}

impl Transport for Usart1 {
    fn send(&mut self, frame: &[u8]) -> bool {
        interrupt::free(|cs| {
            let mut tx = TX.borrow(cs).borrow_mut();
            if tx.capacity() - tx.len() < frame.len() {
                return false;
            }
            for &b in frame {
                let _ = tx.push_back(b);
            }
            let u = regs::usart1();
            // Clear TXC (write one) so `flush` sees the end of this data.
            write_reg!(u.ucsr1a(), U2X1 | TXC1);
            write_reg!(u.ucsr1b(), RXCIE1 | RXEN1 | TXEN1 | UDRIE1);
            true
        })
    }
}

#[avr_device::interrupt(atmega32u4)]
fn USART1_UDRE() {
    interrupt::free(|cs| {
        let u = regs::usart1();
        match TX.borrow(cs).borrow_mut().pop_front() {
            Some(b) => write_reg!(u.udr1(), b),
            None => write_reg!(u.ucsr1b(), RXCIE1 | RXEN1 | TXEN1),
        }
    });
}

#[avr_device::interrupt(atmega32u4)]
fn USART1_RX() {
    interrupt::free(|cs| {
        let byte = regs::usart1().udr1().read().bits();
        // A full queue drops the byte; the de-framer resyncs and counts it.
        let _ = RX.borrow(cs).borrow_mut().push_back(byte);
    });
}
