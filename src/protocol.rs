//! The UART line protocol of the firmware: parse a target line, format the answer.
