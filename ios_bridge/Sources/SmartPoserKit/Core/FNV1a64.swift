import Foundation

/// 64-bit FNV-1a, streaming.
struct FNV1a64 {
    private(set) var value: UInt64 = 0xcbf2_9ce4_8422_2325
    mutating func add(_ data: Data) {
        for b in data {
            value ^= UInt64(b)
            value = value &* 0x0000_0100_0000_01b3
        }
    }
}
