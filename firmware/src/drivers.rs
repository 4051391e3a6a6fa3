//! Drivers for the board's converters, generic over `embedded_hal::spi::SpiDevice`.

use embedded_hal::spi::SpiDevice;
use shared::devices::{dac_encode, AdcError, AdcFrame, ADC_FRAME_LEN, DAC_FRAME_LEN};

/// The NULL command of the ADS131M04 (0x0000), then zeros: one conversion
/// frame is read in the same full-duplex transfer.
pub const ADC_READ_COMMAND: [u8; ADC_FRAME_LEN] = [0; ADC_FRAME_LEN];

/// Why a conversion could not be read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdcReadError<E> {
    /// The SPI bus failed.
    Bus(E),
    /// The frame's CRC did not match.
    Crc,
}

/// A 4-channel, 24-bit ADC of the ADS131M04 class in its default 24-bit
/// word mode, read with one NULL-command transfer per conversion.
pub struct Ads131m04<SPI> {
    spi: SPI,
}

impl<SPI: SpiDevice> Ads131m04<SPI> {
    /// Takes the device (chip select is the device's).
    pub fn new(spi: SPI) -> Self {
        Self { spi }
    }

    /// Reads one conversion frame and checks its CRC.
    pub fn read(&mut self) -> Result<AdcFrame, AdcReadError<SPI::Error>> {
        let mut rx = [0u8; ADC_FRAME_LEN];
        self.spi.transfer(&mut rx, &ADC_READ_COMMAND).map_err(AdcReadError::Bus)?;
        AdcFrame::decode(&rx).map_err(|AdcError::Crc { .. }| AdcReadError::Crc)
    }

    /// Gives the device back.
    pub fn release(self) -> SPI {
        self.spi
    }

    /// The device.
    pub fn spi_mut(&mut self) -> &mut SPI {
        &mut self.spi
    }
}

/// A 16-bit DAC of the DAC8560 class: one 24-bit write, control byte then code.
pub struct Dac8560<SPI> {
    spi: SPI,
    full_scale_n: f32,
}

impl<SPI: SpiDevice> Dac8560<SPI> {
    /// Takes the device; `full_scale_n` is the force of code 0xFFFF.
    pub fn new(spi: SPI, full_scale_n: f32) -> Self {
        Self { spi, full_scale_n }
    }

    /// Writes a force command.
    pub fn write_force(&mut self, force_n: f32) -> Result<[u8; DAC_FRAME_LEN], SPI::Error> {
        let bytes = dac_encode(force_n, self.full_scale_n);
        self.spi.write(&bytes)?;
        Ok(bytes)
    }

    /// Gives the device back.
    pub fn release(self) -> SPI {
        self.spi
    }

    /// The device.
    pub fn spi_mut(&mut self) -> &mut SPI {
        &mut self.spi
    }
}
