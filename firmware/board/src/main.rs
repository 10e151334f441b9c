//! mocas firmware for the Bare Conductive Touch Board: the hardware glue
//! around `mocas_firmware::App`. Everything that can run on a PC lives in
//! the `mocas-firmware` crate; this file only wires it to the ATmega32U4.
#![no_std]
#![no_main]
#![feature(asm_experimental_arch, abi_avr_interrupt)]

mod clock;
mod regs;
mod sleep;
mod twi;
mod usart;
mod watchdog;

use mocas_firmware::mpr121::Config;
use mocas_firmware::{Action, App};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // Stop feeding the watchdog: it resets the chip, and the host sees a
    // Boot event with cause Watchdog.
    loop {
        avr_device::asm::nop();
    }
}

#[avr_device::entry]
fn main() -> ! {
    let cause = watchdog::reset_cause();
    watchdog::enable();
    clock::init();
    sleep::init();
    let mut serial = usart::Usart1::new();
    let twi = twi::Twi::new();
    // Safety: every static the interrupt handlers touch is initialised.
    unsafe { avr_device::interrupt::enable() };

    let mut app = App::new(twi, Config::default(), 0);
    app.start(cause, &mut serial);

    let mut period_ms = (app.sample_period_us() / 1000) as u16;
    let mut next_sample = clock::millis().wrapping_add(period_ms);
    let mut received = [0u8; 16];
    loop {
        watchdog::feed();
        let n = serial.receive(&mut received);
        if n > 0 {
            match app.on_bytes(&received[..n], &mut serial) {
                Action::None => {}
                Action::SetSamplePeriod(us) => {
                    period_ms = (us / 1000) as u16;
                    next_sample = clock::millis().wrapping_add(period_ms);
                }
                Action::EnterBootloader => {
                    serial.flush();
                    watchdog::enter_bootloader();
                }
            }
        }
        // Signed distance to the next sample time, robust to wrap-around.
        let due = clock::millis().wrapping_sub(next_sample) as i16 >= 0;
        if due {
            app.tick(clock::micros(), &mut serial);
            next_sample = next_sample.wrapping_add(period_ms);
            if (clock::millis().wrapping_sub(next_sample) as i16) > 0 {
                // Fell more than a period behind (bus recovery, a slow
                // command): restart the schedule rather than burst.
                next_sample = clock::millis().wrapping_add(period_ms);
            }
            continue;
        }
        sleep::until(|cs| {
            let tick = clock::millis_in(cs).wrapping_sub(next_sample) as i16 >= 0;
            (tick || usart::Usart1::has_input(cs)).then_some(())
        });
    }
}
