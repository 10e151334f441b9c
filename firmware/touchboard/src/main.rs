//! mocas firmware for the Bare Conductive Touch Board: the hardware glue
//! around `mocas_firmware::App`. Everything that can run on a PC lives in
//! the `mocas-firmware` crate; this file only wires it to the ATmega32U4.
#![no_std]
// Every unsafe block says why it is sound (`// Safety:` above it).
#![warn(clippy::undocumented_unsafe_blocks)]
#![no_main]
#![feature(asm_experimental_arch, abi_avr_interrupt)]

mod hal;
mod rt;
mod schedule;

#[cfg(all(feature = "usb", feature = "usart"))]
compile_error!("choose one transport: feature `usb` (the default) or `usart` (with --no-default-features)");
#[cfg(not(any(feature = "usb", feature = "usart")))]
compile_error!("no transport: enable feature `usb` or `usart`");

#[cfg(feature = "usart")]
use hal::usart;
#[cfg(feature = "usb")]
use hal::usb;
use hal::{clock, sleep, twi, watchdog};

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;
use mocas_firmware::mpr121::{Config, TOUCH_BOARD_ADDRESS};
use mocas_firmware::{Action, App};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // Stop feeding the watchdog: it resets the chip, and the host sees a
    // Boot event with cause Watchdog.
    loop {
        avr_device::asm::nop();
    }
}

/// Tells the timer what the next background burst reads, and turns bursts
/// on or off with the sensor's health. (Not inlined: four callers.)
#[inline(never)]
fn arm_next_burst(app: &mut App<twi::Twi>) {
    if app.sensor_ok() {
        let with_status = app.next_read_has_status();
        let (pointer, len) = app.burst_span(with_status);
        schedule::set_next_burst(pointer, len, with_status);
    }
    twi::enable_bursts(app.sensor_ok());
}

/// Counts `n` sample periods that produced no reading. (Not inlined: four
/// callers.)
#[inline(never)]
fn count_missed(app: &mut App<twi::Twi>, n: u8) {
    for _ in 0..n {
        app.count_missed_sample();
    }
}

// The application state and the loop's buffers live in static storage:
// the AVR reaches a stack slot more than 63 bytes into `main`'s frame only
// through a frame-pointer adjustment with interrupts off, several
// instructions per access, while a static is one absolute address.
static mut APP: MaybeUninit<App<twi::Twi>> = MaybeUninit::uninit();
static mut RECEIVED: [u8; 64] = [0; 64];
static mut BURST: [u8; twi::BUFFER] = [0; twi::BUFFER];

/// Builds the application in `APP`. Not inlined, so that the temporary the
/// value is built in lives in this function's frame, popped on return,
/// rather than in `main`'s for ever.
#[inline(never)]
fn init_app(twi: twi::Twi) -> &'static mut App<twi::Twi> {
    // Safety: called once, from `main`, before anything else refers to APP.
    unsafe { (*addr_of_mut!(APP)).write(App::new(twi, Config::default(), 0)) }
}

#[avr_device::entry]
fn main() -> ! {
    let cause = watchdog::reset_cause();
    watchdog::enable();
    clock::init();
    sleep::init();
    #[cfg(feature = "usart")]
    let mut serial = usart::Usart1::new();
    #[cfg(feature = "usb")]
    let mut serial = usb::init();
    let twi = twi::Twi::new(TOUCH_BOARD_ADDRESS);
    // Safety: every static the interrupt handlers touch is initialised.
    unsafe { avr_device::interrupt::enable() };

    let app = init_app(twi);
    // Safety: `main` runs once and never returns; these are its only
    // references to the buffers, and no interrupt handler touches them.
    let (received, burst) = unsafe { (&mut *addr_of_mut!(RECEIVED), &mut *addr_of_mut!(BURST)) };
    app.start(cause, &mut serial);
    schedule::set_period_ms(app.sample_period_ms());
    arm_next_burst(app);
    loop {
        watchdog::feed();
        let n = serial.receive(received);
        if serial.bootloader_touched() {
            serial.flush();
            watchdog::enter_bootloader();
        }
        if serial.take_opened() {
            app.announce(&mut serial);
            arm_next_burst(app);
        }
        if n > 0 {
            match app.on_bytes(&received[..n], &mut serial) {
                Action::Continue => {}
                Action::SetSamplePeriod(_) => schedule::set_period_ms(app.sample_period_ms()),
                Action::EnterBootloader => {
                    serial.flush();
                    watchdog::enter_bootloader();
                }
            }
            arm_next_burst(app);
        }
        // Sample times at which no burst could start (the main loop was
        // behind): they come after the burst still waiting to be taken, if
        // there is one, so they are counted after it, in sequence order.
        // A parked burst is older than any missed or discarded sample time,
        // and than the burst after it: it goes first, and the rest waits
        // for the next pass.
        let holding = twi::holding();
        let missed = if holding { 0 } else { schedule::take_missed() };
        if !holding && twi::take_discarded() {
            app.count_missed_sample();
        }
        // The normal path: a background burst finished. Arm the next one
        // first, since the timer may start it while this one is processed.
        if let Some((result, at_us)) = twi::take_burst(burst) {
            arm_next_burst(app);
            let burst = result.map(|(len, with_status)| (&burst[..len], with_status));
            app.tick_with_burst(burst, at_us, &mut serial);
            if let Some(step) = app.take_phase_step() {
                schedule::steer(step.delay_us, step.trim_256ths_us);
            }
            count_missed(app, missed);
            // More may have arrived meanwhile; look again before sleeping.
            sleep::notify();
            continue;
        }
        count_missed(app, missed);
        // The sensor is down or starting: sample times still produce frames
        // (flagged I2C error) and step the sensor's (re)start. A period
        // that passed while an earlier one was still being handled is
        // counted, so the sequence still advances once a period.
        let due = if app.sensor_ok() { 0 } else { schedule::take_due() };
        if due > 0 {
            count_missed(app, due - 1);
            app.tick(clock::micros(), &mut serial);
            if app.sensor_ok() {
                // The sensor came up in this tick: sample times that passed
                // during it had no reading. Counted, unless the stream only
                // starts now (sequence 0 is the first burst).
                let late = schedule::take_due();
                if !app.take_stream_started() {
                    count_missed(app, late);
                }
            }
            arm_next_burst(app);
            sleep::notify();
            continue;
        }
        // Sleep through the wake-ups that need nothing from the main loop
        // (every TWI byte and every transmitted byte wakes the CPU).
        sleep::until_work();
    }
}
