import Foundation

/// The watch -> phone wire format for batches of watch samples (platform-free; WatchConnectivity carries it
/// as `sendMessageData` payloads).
///
/// ```
/// offset  size  field
/// 0       3     magic "SPW" (0x53 0x50 0x57)
/// 3       1     version, 1
/// 4       2     count N, unsigned 16-bit little-endian, 1 ... maxSamples (64)
/// 6       64*N  N samples, each 8 IEEE-754 binary64 little-endian values:
///               timestamp (s), attitude x, y, z, w (CMQuaternion order), userAcceleration x, y, z (g)
/// ```
/// A message is exactly `6 + 64 N` bytes. `decode` refuses, with `SmartPoserError.watchLink`, a wrong
/// magic or version, a count of 0 or above `maxSamples`, and data shorter (truncated) or longer
/// (oversized) than the count says; it never traps. Values are carried as sent: the frame assembler
/// checks timestamps, quaternions and finiteness when the samples are fed.
public enum WatchSampleCodec: Sendable {
    public static let magic: [UInt8] = [0x53, 0x50, 0x57]
    public static let version: UInt8 = 1
    /// The largest batch a message may carry (2.6 s at 25 Hz).
    public static let maxSamples = 64
    public static let headerSize = 6
    public static let sampleSize = 64
    /// The largest valid message in bytes.
    public static var maxMessageSize: Int { headerSize + maxSamples * sampleSize }

    /// One message holding `samples` (1 ... maxSamples of them).
    public static func encode(_ samples: [WatchSample]) throws -> Data {
        guard (1...maxSamples).contains(samples.count) else {
            throw SmartPoserError.watchLink("a batch holds 1 to \(maxSamples) samples, not \(samples.count)")
        }
        var data = Data(capacity: headerSize + samples.count * sampleSize)
        data.append(contentsOf: magic)
        data.append(version)
        let n = UInt16(samples.count).littleEndian
        withUnsafeBytes(of: n) { data.append(contentsOf: $0) }
        for s in samples {
            for v in [s.timestamp, s.attitude.x, s.attitude.y, s.attitude.z, s.attitude.w,
                      s.userAccelerationG.x, s.userAccelerationG.y, s.userAccelerationG.z] {
                withUnsafeBytes(of: v.bitPattern.littleEndian) { data.append(contentsOf: $0) }
            }
        }
        return data
    }

    /// The samples of one message, or `SmartPoserError.watchLink` saying what is wrong with it.
    public static func decode(_ data: Data) throws -> [WatchSample] {
        let bytes = [UInt8](data.prefix(maxMessageSize + 1))
        guard bytes.count >= headerSize else {
            throw SmartPoserError.watchLink("message of \(bytes.count) bytes is shorter than the \(headerSize)-byte header")
        }
        guard Array(bytes[0..<3]) == magic else { throw SmartPoserError.watchLink("not a SmartPoser watch batch (bad magic)") }
        guard bytes[3] == version else {
            throw SmartPoserError.watchLink("watch batch version \(bytes[3]); this package reads version \(version): update the watch or phone app")
        }
        let count = Int(bytes[4]) | Int(bytes[5]) << 8
        guard (1...maxSamples).contains(count) else {
            throw SmartPoserError.watchLink("batch count \(count) is outside 1...\(maxSamples)")
        }
        let expected = headerSize + count * sampleSize
        guard data.count >= expected else {
            throw SmartPoserError.watchLink("truncated batch: \(data.count) bytes, \(count) samples need \(expected)")
        }
        guard data.count == expected else {
            throw SmartPoserError.watchLink("oversized batch: \(data.count) bytes, \(count) samples need \(expected)")
        }
        func double(_ offset: Int) -> Double {
            var bits: UInt64 = 0
            for k in 0..<8 { bits |= UInt64(bytes[offset + k]) << (8 * UInt64(k)) }
            return Double(bitPattern: bits)
        }
        return (0..<count).map { i in
            let o = headerSize + i * sampleSize
            let v = (0..<8).map { double(o + 8 * $0) }
            return WatchSample(timestamp: v[0], attitude: Quaternion(x: v[1], y: v[2], z: v[3], w: v[4]), userAccelerationG: Vec3(v[5], v[6], v[7]))
        }
    }
}
