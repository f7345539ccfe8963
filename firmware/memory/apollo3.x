/* SparkFun Edge (Ambiq Apollo3, AMA3B1KK): the Ambiq secure bootloader owns the first 48 KB of
   flash and starts the application at 0xC000; 384 KB of SRAM. */
MEMORY
{
  FLASH : ORIGIN = 0x0000C000, LENGTH = 960K
  RAM   : ORIGIN = 0x10000000, LENGTH = 384K
}
