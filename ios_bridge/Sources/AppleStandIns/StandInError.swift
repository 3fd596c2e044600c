// The error the Apple stand-ins throw: this target is linked only on Linux (the build and the tests), never
// into SmartPoserKit on Apple platforms, and it cannot see SmartPoserKit's `SmartPoserError` (SmartPoserKit
// depends on it, not the other way). SmartPoserKit's adapters map it to `SmartPoserError.platformUnavailable`.
#if !canImport(Darwin)
import Foundation

/// What a stand-in refuses: a framework feature this platform does not have, or a value Apple's API would reject.
public enum StandInError: Error, Equatable, CustomStringConvertible, Sendable {
    /// The real framework would be needed (no model loader, no compiler, no paired device).
    case unavailable(String)
    /// An argument the real API refuses (e.g. an invalid MLMultiArray shape).
    case invalidArgument(String)

    public var description: String {
        switch self {
        case let .unavailable(what): return "not available on this platform: \(what)"
        case let .invalidArgument(why): return "invalid argument: \(why)"
        }
    }
}
#endif
